//! The error floor of POD-DeepONet's output basis: how well the first q POD modes of the training
//! responses (the basis `pod-deeponet` fits in `fit_training_data`) can represent the test records at
//! all, whatever its branch learns. Each test record's best approximation in the span of the training
//! mean plus q modes is its orthogonal projection; its relative L2 error (tension: of the fluctuation,
//! as the reports score it) is a floor no POD-DeepONet with q modes gets under.
//!
//! `cargo run --release --example pod_floor -- FILE.npz [q ...]` (default q: 25 50 100 200 400), on a
//! dataset with a `split` array (the accuracy bench's cached cases: ~/.cache/seakeep/paper-data/).

use std::path::PathBuf;

use seakeep::dataset::{self, Response, SPLIT_TEST, SPLIT_TRAIN};
use seakeep::operators::deeponet::PodBasis;
use seakeep::operators::metrics;
use tch::{Kind, Tensor};

/// A split's records of one response as `[n, nt]` f64 (None: the dataset lacks the response).
fn response(split: &dataset::Dataset, response: Response) -> Option<Tensor> {
    let values = split.responses.get(&response)?;
    Some(
        Tensor::from_slice(values)
            .view([split.len() as i64, split.nt() as i64])
            .to_kind(Kind::Double),
    )
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let path = PathBuf::from(args.next().ok_or_else(|| {
        anyhow::anyhow!("usage: pod_floor FILE.npz [q ...] (a dataset with a split array)")
    })?);
    let mut qs: Vec<usize> = args.map(|a| a.parse()).collect::<Result<_, _>>()?;
    if qs.is_empty() {
        qs = vec![25, 50, 100, 200, 400];
    }
    let ds = dataset::read_path(&path)?;
    let (train, test) = (
        dataset::select_split(&ds, SPLIT_TRAIN)?,
        dataset::select_split(&ds, SPLIT_TEST)?,
    );
    let nt = ds.nt();
    println!(
        "{}: {} training and {} test records of {nt} points",
        path.display(),
        train.len(),
        test.len()
    );
    print!("{:<8} {:>12}", "response", "mean only");
    for q in &qs {
        print!(" {:>9}", format!("q = {q}"));
    }
    println!("  (test relative L2 of the projection; tension: of its fluctuation)");
    for r in Response::ALL {
        let (Some(y_train), Some(y_test)) = (self::response(&train, r), self::response(&test, r))
        else {
            continue;
        };
        let fluct = r == Response::Tension;
        // The test error as the reports score it: relative L2, of the fluctuation for tension.
        let score = |approx: &Tensor| {
            let m = metrics::evaluate(approx, &y_test);
            if fluct {
                m.fluct_rel_l2
            } else {
                m.rel_l2
            }
        };
        let most = qs
            .iter()
            .copied()
            .max()
            .unwrap_or(0)
            .min(train.len().min(nt)) as i64;
        let basis = PodBasis::fit(&y_train, most)?;
        print!(
            "{:<8} {:>12.4}",
            r.name(),
            score(&basis.first(0).project(&y_test))
        );
        for &q in &qs {
            print!(
                " {:>9.4}",
                score(&basis.first((q as i64).min(most)).project(&y_test))
            );
        }
        println!();
    }
    Ok(())
}
