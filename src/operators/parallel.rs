//! Records split across threads. A batch's records are independent through every kind's forward pass,
//! so several cores can each take a contiguous block of them, one libtorch thread apiece, instead of
//! sharing every operation (libtorch's intra-op parallelism, what a plain PyTorch loop gets): at the
//! sizes of these networks each split product waits at a barrier and each elementwise op forks and
//! joins, so two blocks on two cores beat one pass on two threads (bench/results/peers.md, "The
//! lever: a big prediction's records split across threads"). Predictions
//! (`TrainedModel::predict_tensor`) go through here. Training steps do not: split the same way (each
//! block's backward pass accumulating into the shared parameters) they were no faster, and slower for
//! FNO and DeepONet (same page).

use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};
use std::sync::OnceLock;

static SPLIT_RECORDS: AtomicBool = AtomicBool::new(true);

/// How predictions use several libtorch threads, process-wide: `true` (the default) splits the records
/// into blocks, one thread each; `false` runs every operation on all the threads (libtorch's intra-op
/// parallelism), as a plain PyTorch loop does. For side-by-side benchmarks (`seakeep bench operators
/// --intra-op`, examples/par_predict.rs).
pub fn set_split_records(split: bool) {
    SPLIT_RECORDS.store(split, Ordering::Relaxed);
}

/// Values several threads of one `blocks` call read at once: a network, its parameters and the
/// batch's tensors. tch's `Tensor` is `Send` but not `Sync`; sharing is sound for what the block
/// closures do with it: they only read tensors, under no-grad (libtorch tensors may be read from
/// several threads at once; their reference counts and version counters are atomic). The only lazily
/// built state of a network (`SpectralConv`'s DFT bases) sits behind a `OnceLock`.
pub(crate) struct Shared<T>(pub T);

// SAFETY: see the type's documentation: only read.
unsafe impl<T> Sync for Shared<T> {}

impl<T> Shared<T> {
    /// The shared values (through a method, so that a closure captures the whole `Shared`, which is
    /// `Sync`, rather than its field, which is not).
    pub(crate) fn get(&self) -> &T {
        &self.0
    }
}

/// The setting of `set_split_records`.
pub fn split_records() -> bool {
    SPLIT_RECORDS.load(Ordering::Relaxed)
}

static PREDICT_CHUNK: AtomicI64 = AtomicI64::new(0);

/// Records per forward pass (per libtorch thread) at prediction time, process-wide: 0 (the default)
/// leaves it to each network (`NeuralOperator::predict_chunk`); a positive count overrides every
/// network's. For side-by-side benchmarks (examples/par_predict.rs, env CHUNKS).
pub fn set_predict_chunk(records: i64) {
    PREDICT_CHUNK.store(records.max(0), Ordering::Relaxed);
}

/// `net`'s records per pass, or the count `set_predict_chunk` set.
pub(crate) fn predict_chunk(net: &dyn super::NeuralOperator) -> i64 {
    match PREDICT_CHUNK.load(Ordering::Relaxed) {
        0 => net.predict_chunk().max(1),
        n => n,
    }
}

/// One core's level-2 cache in bytes: the level-2 data or unified cache of cpu0 in Linux's sysfs
/// (`/sys/devices/system/cpu/cpu0/cache/index*/`), read once; `None` where that is not to be read.
pub fn l2_cache_bytes() -> Option<i64> {
    static L2: OnceLock<Option<i64>> = OnceLock::new();
    *L2.get_or_init(|| {
        let dir = std::fs::read_dir("/sys/devices/system/cpu/cpu0/cache").ok()?;
        let read = |p: &std::path::Path, f: &str| std::fs::read_to_string(p.join(f)).ok();
        dir.flatten().map(|e| e.path()).find_map(|p| {
            let level = read(&p, "level")?;
            let kind = read(&p, "type")?;
            (level.trim() == "2" && matches!(kind.trim(), "Data" | "Unified"))
                .then(|| cache_size_bytes(&read(&p, "size")?))?
        })
    })
}

/// sysfs's cache size ("512K", "2048K", "1M") in bytes.
fn cache_size_bytes(text: &str) -> Option<i64> {
    let t = text.trim();
    let (digits, unit) = t.split_at(t.find(|c: char| !c.is_ascii_digit()).unwrap_or(t.len()));
    let n: i64 = digits.parse().ok()?;
    let scale = match unit {
        "" => 1,
        "K" => 1 << 10,
        "M" => 1 << 20,
        "G" => 1 << 30,
        _ => return None,
    };
    Some(n * scale).filter(|&b| b > 0)
}

/// Blocks to split `n` records into: one per libtorch thread of the caller, each of at least `min`
/// records; 1 means "do not split".
pub(crate) fn parts(n: i64, min: i64) -> i64 {
    if !split_records() {
        return 1;
    }
    i64::from(tch::get_num_threads().max(1))
        .min(n / min.max(1))
        .max(1)
}

/// `f(start, len)` for `parts` contiguous blocks of `n` records, each on a thread running one libtorch
/// thread: the first on the calling thread (warm: its allocator arena and caches already hold a
/// pass's buffers), the others on the long-lived threads of `pool`; the results in block order. A panic
/// in a block is raised again here. The caller's libtorch thread count is set again at the end (a new
/// thread's first parallel op also starts from the count set last by any thread).
pub(crate) fn blocks<R: Send>(n: i64, parts: i64, f: impl Fn(i64, i64) -> R + Sync) -> Vec<R> {
    let threads = tch::get_num_threads();
    let range = |i: i64| (n * i / parts, n * (i + 1) / parts - n * i / parts);
    let others: Vec<std::sync::Mutex<Option<R>>> =
        (1..parts).map(|_| std::sync::Mutex::new(None)).collect();
    let f = &f;
    let first = pool().in_place_scope(|scope| {
        for (i, slot) in (1..parts).zip(&others) {
            let (start, len) = range(i);
            scope.spawn(move |_| {
                tch::set_num_threads(1);
                let out = f(start, len);
                *slot.lock().unwrap_or_else(|e| e.into_inner()) = Some(out);
            });
        }
        tch::set_num_threads(1);
        let (start, len) = range(0);
        f(start, len)
    });
    tch::set_num_threads(threads);
    let mut out = vec![first];
    out.extend(others.into_iter().map(|slot| {
        slot.into_inner()
            .unwrap_or_else(|e| e.into_inner())
            .expect("every block ran (a panic would have been raised)")
    }));
    out
}

/// The threads that run the blocks after the first: one per core but the caller's, started on first
/// use and kept. With a thread spawned per call instead, a 1,000-record batch over HTTP was no faster
/// than one pass on two libtorch threads (1.24 against 1.03 s, 1.36 against 1.28 s of compute), while
/// in a process of few threads it was (bench/results/peers.md); a new thread starts with cold caches,
/// and in the server, a process of many threads, probably shares a malloc arena with another.
fn pool() -> &'static rayon::ThreadPool {
    static POOL: OnceLock<rayon::ThreadPool> = OnceLock::new();
    POOL.get_or_init(|| {
        let cores = std::thread::available_parallelism().map_or(2, |c| c.get());
        rayon::ThreadPoolBuilder::new()
            .num_threads(cores.max(2) - 1)
            .thread_name(|i| format!("seakeep-blocks-{i}"))
            .build()
            .expect("starting the prediction block threads")
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn cache_sizes_read_as_sysfs_writes_them() {
        assert_eq!(super::cache_size_bytes("512K\n"), Some(512 << 10));
        assert_eq!(super::cache_size_bytes("2048K"), Some(2 << 20));
        assert_eq!(super::cache_size_bytes("1M"), Some(1 << 20));
        assert_eq!(super::cache_size_bytes("32768"), Some(32768));
        assert_eq!(super::cache_size_bytes("0K"), None);
        assert_eq!(super::cache_size_bytes("12X"), None);
        assert_eq!(super::cache_size_bytes(""), None);
    }
}
