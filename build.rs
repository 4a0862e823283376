//! Embeds the libtorch library directory as an rpath, so `seakeep` and the test binaries run without a
//! hand-set LD_LIBRARY_PATH. torch-sys finds libtorch through LIBTORCH (set by the Makefile from
//! scripts/libtorch.sh, or by a user with their own libtorch).
fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    println!("cargo:rerun-if-env-changed=LIBTORCH_LIB");
    let lib = std::env::var("LIBTORCH_LIB")
        .ok()
        .or_else(|| std::env::var("LIBTORCH").ok().map(|d| format!("{d}/lib")));
    if let Some(lib) = lib {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    }
    // The libtorch version we compile against, reported by `GET /v1/version`.
    let version = std::env::var("LIBTORCH")
        .ok()
        .and_then(|d| {
            std::fs::read_to_string(format!("{d}/include/torch/headeronly/version.h")).ok()
        })
        .map(|h| {
            let part = |name: &str| {
                h.lines()
                    .find_map(|l| l.strip_prefix(&format!("#define TORCH_VERSION_{name} ")))
                    .map(|v| v.trim().to_string())
                    .unwrap_or_else(|| "?".into())
            };
            format!("{}.{}.{}", part("MAJOR"), part("MINOR"), part("PATCH"))
        })
        .unwrap_or_else(|| "unknown".to_string());
    println!("cargo:rustc-env=SEAKEEP_LIBTORCH_VERSION={version}");
    // The git revision a run was trained with is recorded in its metadata.
    // In a git worktree `.git` is a file and HEAD lives elsewhere: ask git where (a path that does not
    // exist would rerun this script, and rebuild the crate, on every build).
    for name in ["HEAD", "logs/HEAD"] {
        let path = std::process::Command::new("git")
            .args(["rev-parse", "--git-path", name])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_else(|| format!(".git/{name}"));
        println!("cargo:rerun-if-changed={path}");
    }
    let rev = std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".to_string());
    println!("cargo:rustc-env=SEAKEEP_GIT_REV={rev}");
    // The simulator's own sources and platform data, digested: the paper benches cache simulated datasets
    // under this key, so a change anywhere else (operators, server, docs) reuses them and a change of the
    // simulator never does.
    println!(
        "cargo:rustc-env=SEAKEEP_SIMULATOR_SOURCE={}",
        simulator_source_digest()
    );
    // sqlx::migrate! embeds migrations/ at compile time: a new migration must rebuild the crate.
    println!("cargo:rerun-if-changed=migrations");
    embed_dashboard();
}

/// The dashboard's files (`dashboard/`), embedded in the binary through a generated table of
/// `(path, bytes)` pairs, so `seakeep serve` needs no separate build step or asset directory.
fn embed_dashboard() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("dashboard");
    println!("cargo:rerun-if-changed={}", root.display());
    let mut files = Vec::new();
    collect(&root, &root, &mut files);
    files.sort();
    let mut out = String::from("&[\n");
    for (rel, abs) in &files {
        println!("cargo:rerun-if-changed={abs}");
        out.push_str(&format!("    ({rel:?}, include_bytes!({abs:?})),\n"));
    }
    out.push_str("]\n");
    let dest = std::path::Path::new(&std::env::var("OUT_DIR").unwrap()).join("dashboard_assets.rs");
    std::fs::write(dest, out).expect("writing the dashboard asset table");
}

fn collect(root: &std::path::Path, dir: &std::path::Path, files: &mut Vec<(String, String)>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            println!("cargo:rerun-if-changed={}", path.display());
            collect(root, &path, files);
        } else {
            let rel = path
                .strip_prefix(root)
                .unwrap()
                .to_string_lossy()
                .replace('\\', "/");
            files.push((rel, path.display().to_string()));
        }
    }
}

/// FNV-1a (64 bit) over the relative paths and bytes of `src/sea/` and `data/platforms/`, in path order.
fn simulator_source_digest() -> String {
    fn walk(dir: &std::path::Path, files: &mut Vec<std::path::PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, files);
            } else {
                files.push(p);
            }
        }
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    for sub in ["src/sea", "data/platforms"] {
        println!("cargo:rerun-if-changed={}", root.join(sub).display());
        walk(&root.join(sub), &mut files);
    }
    files.sort();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for f in &files {
        let rel = f.strip_prefix(root).unwrap_or(f);
        eat(rel.to_string_lossy().as_bytes());
        eat(&std::fs::read(f).unwrap_or_default());
    }
    format!("{h:016x}")
}
