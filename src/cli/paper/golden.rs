//! What the two benches write, from the rows of the committed runs (bench/results/*/results.csv), against
//! the text main's code wrote for the same rows before the aggregation moved to `seakeep::bench`
//! (testdata/*.md, captured at 127c407). Lines naming the machine and the build are left out.

use std::collections::BTreeMap;
use std::path::PathBuf;

use seakeep::bench::TrialResult;
use seakeep::dataset::{Dataset, Response};
use seakeep::operators::Predictability;

use super::accuracy::{self, AccuracyArgs, Clock};
use super::{report, CaseData, PaperArgs, TrialRow};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A committed results.csv, each row a map from column name to text.
fn csv(path: &str) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(root().join(path)).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|l| {
            let cells = l.split(',').map(str::to_string);
            header.iter().map(|h| h.to_string()).zip(cells).collect()
        })
        .collect()
}

/// The column `name` of a CSV row, parsed (an empty cell: none).
fn get<T: std::str::FromStr>(c: &BTreeMap<String, String>, name: &str) -> Option<T>
where
    T::Err: std::fmt::Debug,
{
    let v = &c[name];
    (!v.is_empty()).then(|| v.parse().unwrap())
}

/// The columns both benches write.
fn result(c: &BTreeMap<String, String>) -> TrialResult {
    let f = |name: &str| -> f64 { get(c, name).unwrap() };
    TrialResult {
        case: f("case") as u8,
        response: c["response"].clone(),
        trial: f("trial") as usize,
        seed: f("seed") as u64,
        params: f("params") as i64,
        epochs: f("epochs") as usize,
        iterations: f("iterations") as usize,
        best_epoch: f("best_epoch") as usize,
        train_s: f("train_s"),
        mse: f("mse"),
        rel_l2: f("rel_l2"),
        trivial_rel_l2: f("trivial_rel_l2"),
        skill: f("skill"),
        fluct_rel_l2: f("fluct_rel_l2"),
        predict_1000_s: get(c, "predict_1000_s"),
        error: get(c, "error"),
    }
}

pub fn paper_rows() -> Vec<TrialRow> {
    let mut rows: Vec<TrialRow> = csv("bench/results/paper/results.csv")
        .into_iter()
        .map(|c| TrialRow {
            result: result(&c),
            kind: c["kind"].clone(),
            n_train: get(&c, "n_train").unwrap(),
            n_test: get(&c, "n_test").unwrap(),
            paper_budget: c["paper_budget"].clone(),
            capped: get(&c, "capped").unwrap(),
            records_per_s: get(&c, "records_per_s").unwrap(),
            projected_full_s: get(&c, "projected_full_s").unwrap(),
            trivial_mse: get(&c, "trivial_mse").unwrap(),
            note: get(&c, "note"),
        })
        .collect();
    // one failed trial, so that the failure paths are written too
    rows.push(TrialRow {
        result: TrialResult {
            case: 2,
            response: "surge".into(),
            trial: 9,
            seed: 9,
            error: Some("diverged".into()),
            ..Default::default()
        },
        kind: "gru".into(),
        ..Default::default()
    });
    rows
}

pub fn accuracy_rows() -> Vec<accuracy::Row> {
    let mut rows: Vec<accuracy::Row> = csv("bench/results/accuracy/results.csv")
        .into_iter()
        .map(|c| accuracy::Row {
            result: result(&c),
            model: c["model"].clone(),
            cpu_s: get(&c, "cpu_s").unwrap(),
            reach_0_1_s: get(&c, "reach_0_1_s"),
            reach_0_05_s: get(&c, "reach_0_05_s"),
        })
        .collect();
    rows.push(accuracy::Row {
        result: TrialResult {
            case: 7,
            response: "heave".into(),
            error: Some("out of memory".into()),
            ..Default::default()
        },
        model: "wno".into(),
        ..Default::default()
    });
    rows
}

fn empty_dataset() -> Dataset {
    Dataset {
        t: vec![],
        eta: vec![],
        responses: BTreeMap::new(),
        ic: vec![],
        hs: vec![],
        tz: vec![],
        seed: vec![],
        split: None,
    }
}

fn predictability(k: f64) -> Predictability {
    Predictability {
        response: Response::Heave,
        linear_mse: 0.0,
        fit_records: 10,
        ridge_records: 5,
        heldout_records: 5,
        heldout: "validation+test".into(),
        ridge: 0.1,
        noncausal_taps: 1,
        causal_taps: 2,
        with_ic: false,
        seconds: 0.5,
        explained_variance: 0.9 + k,
        linear_rel_l2: 0.2 + k,
        linear_skill: 0.8 - k,
        trivial_mse: 1.5e-3 * (1.0 + k),
        trivial_rel_l2: 1.0 + k,
        records_used: 20,
        records_total: 40,
    }
}

fn case_data(case: u8, response: Response, k: usize) -> CaseData {
    CaseData {
        case,
        response,
        path: PathBuf::from(format!("case{case}.npz")),
        ds: empty_dataset(),
        sim_seconds: 12.5 * k as f64 + 0.25,
        cached: k.is_multiple_of(2),
        sizes: [40 + k, 5, 6],
        sea_states: 3 + k,
        full_train: 4000,
        predictability: if k == 3 {
            Err("too few records".into())
        } else {
            Ok(predictability(k as f64 / 100.0))
        },
    }
}

/// Leaves out the line naming the machine and the revision of the build.
fn stable(text: &str) -> String {
    text.lines()
        .filter(|l| !l.starts_with("- Machine:"))
        .map(|l| l.replace(seakeep::build_info::GIT_REVISION, "REV"))
        .map(|l| l.replace(seakeep::build_info::LIBTORCH_VERSION, "LIBTORCH"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// report.md (less the machine and the build), results.csv and summary.csv of a bench written to `dir`.
fn outputs(dir: &std::path::Path) -> String {
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap();
    format!(
        "{}\n==== results.csv\n{}\n==== summary.csv\n{}",
        stable(&read("report.md")),
        read("results.csv"),
        read("summary.csv")
    )
}

pub fn paper_report() -> String {
    let dir = tempfile::tempdir().unwrap();
    let mut data = Vec::new();
    for case in [1u8, 2, 3, 8] {
        for r in [
            Response::Heave,
            Response::Pitch,
            Response::Tension,
            Response::Surge,
        ] {
            let k = data.len();
            data.push(case_data(case, r, k));
        }
    }
    let args = PaperArgs {
        cases: "1,2,3,8".into(),
        responses: "heave,pitch,tension,surge".into(),
        models: "all".into(),
        scale: 0.01,
        budget_scale: None,
        max_train_s: None,
        max_train_cpu_s: Some(4.0),
        min_eval: 10,
        trials: 3,
        seed: 0,
        threads: 2,
        out: dir.path().to_path_buf(),
        cache_dir: None,
        figure_records: 2,
        peers: false,
        peer_python: "python".into(),
        peer_on: "2:heave".into(),
        peer_fno_epochs: 10,
        peer_gru_epochs: 3,
        command_line: Some("seakeep bench paper --scale 0.01".into()),
    };
    let meta = report::Meta {
        command: "seakeep bench paper --scale 0.01".into(),
        args,
        budget_scale: 0.01,
        seconds: 1234.5,
        load_before: "1.00 2.00 3.00 1/100 42\n".into(),
        load_after: "4.00 5.00 6.00 2/100 43\n".into(),
    };
    report::write(dir.path(), &meta, &data, &paper_rows(), None).unwrap();
    outputs(dir.path())
}

pub fn accuracy_report() -> String {
    let dir = tempfile::tempdir().unwrap();
    let args = AccuracyArgs {
        cases: "2,7".into(),
        responses: "heave,pitch,tension,surge".into(),
        kinds: "linear,fno".into(),
        scale: 0.25,
        min_eval: 0,
        budget_s: 300.0,
        clock: Clock::Cpu,
        trials: 2,
        seed: 0,
        threads: 2,
        precision: Default::default(),
        multi: true,
        peers: true,
        peer_python: "python".into(),
        ceiling_records: 0,
        out: dir.path().to_path_buf(),
        cache_dir: None,
        command_line: Some("seakeep bench accuracy".into()),
        resume: false,
        report_only: false,
    };
    let responses = [
        Response::Heave,
        Response::Pitch,
        Response::Tension,
        Response::Surge,
    ];
    let data: Vec<accuracy::CaseWithPredictability> = [2u8, 7]
        .iter()
        .enumerate()
        .map(|(k, &case)| {
            let pred = responses
                .iter()
                .enumerate()
                .map(|(i, &r)| {
                    let p = if k == 1 && i == 2 {
                        Err("singular".to_string())
                    } else {
                        Ok(predictability(i as f64 / 50.0))
                    };
                    (r, p)
                })
                .collect();
            let ceiling = (k == 1).then(|| Err("no held-out sea state".to_string()));
            (case_data(case, Response::Heave, k), pred, ceiling)
        })
        .collect();
    let mut curves = BTreeMap::new();
    curves.insert((2u8, "heave".to_string()), vec![]);
    curves.insert((7u8, "tension".to_string()), vec![]);
    let rows = accuracy_rows();
    let meta = accuracy::Meta {
        command: "seakeep bench accuracy --budget-s 300".into(),
        revision: seakeep::build_info::GIT_REVISION.into(),
        seconds: 1234.5,
        resumed: None,
        load_before: "1.00 2.00\n".into(),
        load_after: "3.00 4.00\n".into(),
    };
    accuracy::write_outputs(&args, &meta, &data, &rows, &curves).unwrap();
    outputs(dir.path())
}

#[test]
fn paper_bench_writes_what_main_wrote() {
    let now = paper_report();
    let then = std::fs::read_to_string(root().join("src/cli/paper/testdata/paper.md")).unwrap();
    assert!(now == then, "the paper bench's output changed");
}

#[test]
fn accuracy_bench_writes_what_main_wrote() {
    let now = accuracy_report();
    let then = std::fs::read_to_string(root().join("src/cli/paper/testdata/accuracy.md")).unwrap();
    assert!(now == then, "the accuracy bench's output changed");
}
