//! What `seakeep bench accuracy` keeps in its output directory while it runs, so that `--resume` can
//! carry on an interrupted or unfinished run where it stopped: `results.csv` (one row per response of
//! every training so far), `curves.csv` (trial 0's validation curves, for the figures) and `run.json`
//! (the settings every row was measured under, the digest of each case's records, the revisions and
//! simulator sources that measured them, the seconds spent and each case's ceiling). All three are
//! rewritten atomically after every training.
//!
//! A run resumes only under the settings it started with (scale, budget, clock, threads, seeds, ceiling
//! records): anything else is refused with the setting named. It carries on a case only on the records
//! its rows were measured on, compared by digest (`records_digest`), so a change to the simulator's
//! sources that leaves its numbers alone (a refactor) keeps the run, and one that changes them is
//! refused. Failed trainings are not kept as done: a resumed run trains them again.
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;

use seakeep::bench::accuracy::Row;
use seakeep::bench::TrialResult;
use seakeep::dataset::atomic::write_atomic;
use seakeep::dataset::Response;
use seakeep::operators::Precision;
use seakeep::sea::ceiling::Ceiling;

use super::accuracy::{AccuracyArgs, Clock, Curve};

/// Trial 0's validation curves: (case, response) to (model, curve).
pub(super) type Curves = BTreeMap<(u8, String), Vec<(String, Curve)>>;

/// The settings a row was measured under; a run resumes only under the same.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(super) struct Settings {
    pub scale: f64,
    pub min_eval: usize,
    pub budget_s: f64,
    pub clock: String,
    pub threads: usize,
    pub seed: u64,
    pub ceiling_records: usize,
    /// `--precision`; absent (f32) in runs saved before it.
    #[serde(default, skip_serializing_if = "is_f32")]
    pub precision: Precision,
}

fn is_f32(p: &Precision) -> bool {
    *p == Precision::F32
}

impl Settings {
    pub fn of(args: &AccuracyArgs) -> Self {
        Settings {
            scale: args.scale,
            min_eval: args.min_eval,
            budget_s: args.budget_s,
            clock: match args.clock {
                Clock::Cpu => "cpu".into(),
                Clock::Wall => "wall".into(),
            },
            threads: args.threads,
            seed: args.seed,
            ceiling_records: args.ceiling_records,
            precision: args.precision,
        }
    }

    /// The first setting in which `self` (the saved run) and `now` differ, as "name: saved, now".
    fn difference(&self, now: &Settings) -> Option<String> {
        let a = serde_json::to_value(self).ok()?;
        let b = serde_json::to_value(now).ok()?;
        let (a, b) = (a.as_object()?, b.as_object()?);
        a.iter()
            .find(|(k, v)| b.get(*k) != Some(v))
            .map(|(k, v)| format!("{k}: {v} in the saved run, {} now", b[k]))
    }
}

/// `run.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub(super) struct RunFile {
    pub settings: Settings,
    /// Each case's records (`records_digest`): the rows of a case were measured on these.
    #[serde(default)]
    pub records: BTreeMap<u8, String>,
    /// The revisions whose runs measured the rows, oldest first.
    pub revisions: Vec<String>,
    /// The simulator source digests (`build_info::SIMULATOR_SOURCE`) of those runs, oldest first.
    #[serde(default)]
    pub simulator_sources: Vec<String>,
    /// Seconds spent by the runs before this one.
    pub seconds: f64,
    /// How many runs (this one included) the rows come from.
    pub runs: usize,
    /// Each case's ceiling, as measured (or why it could not be).
    pub ceilings: BTreeMap<u8, Result<Ceiling, String>>,
}

/// What a run starts from: nothing, or what the run it resumes left.
pub(super) struct State {
    pub run: RunFile,
    pub rows: Vec<Row>,
    pub curves: Curves,
    /// A run.json written before the records digests named only the simulator's source digest (among
    /// its settings): that digest, for `check_records` to find the records it simulated.
    legacy_source: Option<String>,
}

impl State {
    /// A fresh run, or with `--resume` the saved one in `args.out` (none saved: a fresh run).
    pub fn start(args: &AccuracyArgs) -> anyhow::Result<State> {
        let settings = Settings::of(args);
        let revision = seakeep::build_info::GIT_REVISION.to_string();
        let source = seakeep::build_info::SIMULATOR_SOURCE.to_string();
        let path = args.out.join("run.json");
        if args.report_only && !path.exists() {
            anyhow::bail!(
                "--report-only: {} holds no saved run (run.json)",
                args.out.display()
            );
        }
        if !(args.resume || args.report_only) || !path.exists() {
            return Ok(State {
                run: RunFile {
                    settings,
                    records: BTreeMap::new(),
                    revisions: vec![revision],
                    simulator_sources: vec![source],
                    seconds: 0.0,
                    runs: 1,
                    ceilings: BTreeMap::new(),
                },
                rows: vec![],
                curves: Curves::new(),
                legacy_source: None,
            });
        }
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let not_a_run = || format!("{} is not a saved accuracy run", path.display());
        let mut value: serde_json::Value = serde_json::from_str(&text).with_context(not_a_run)?;
        let legacy_source = value
            .pointer_mut("/settings")
            .and_then(|s| s.as_object_mut())
            .and_then(|s| s.remove("simulator_source"))
            .and_then(|v| v.as_str().map(String::from));
        let mut run: RunFile = serde_json::from_value(value).with_context(not_a_run)?;
        if let (Some(s), true) = (&legacy_source, run.simulator_sources.is_empty()) {
            run.simulator_sources.push(s.clone());
        }
        if let Some(d) = run.settings.difference(&settings) {
            anyhow::bail!(
                "--resume: {} was measured under other settings ({d}); rerun with the saved \
                 settings, or without --resume (or another --out) to start afresh",
                args.out.display()
            );
        }
        // A report written from what is saved (`--report-only`) measures nothing: its build is not
        // one of the run's.
        if !args.report_only {
            if run.revisions.last() != Some(&revision) {
                run.revisions.push(revision);
            }
            if run.simulator_sources.last() != Some(&source) {
                run.simulator_sources.push(source);
            }
            run.runs += 1;
        }
        let rows = read_rows(&args.out.join("results.csv"))?
            .into_iter()
            .filter(|r| r.result.error.is_none())
            .collect();
        let curves = read_curves(&args.out.join("curves.csv"))?;
        Ok(State {
            run,
            rows,
            curves,
            legacy_source,
        })
    }

    /// Refuses to carry on `case` unless `now` (the `records_digest` of its records as this build
    /// simulates them) is the digest of the records its saved rows were measured on; then keeps `now`.
    /// A legacy run saved no digest, only the sources that simulated its records: `cached` gives the
    /// digest of the records those sources left in the cache, if it still holds them.
    pub fn check_records(
        &mut self,
        case: u8,
        now: &str,
        cached: impl FnOnce(&str) -> Option<anyhow::Result<String>>,
    ) -> anyhow::Result<()> {
        let measured = self.rows.iter().any(|r| r.result.case == case);
        let saved = match (self.run.records.get(&case), &self.legacy_source) {
            (Some(saved), _) => Some(saved.clone()),
            (None, _) if !measured => None,
            (None, Some(source)) if source == seakeep::build_info::SIMULATOR_SOURCE => None,
            (None, Some(source)) => match cached(source) {
                Some(digest) => Some(digest.with_context(|| {
                    format!("reading the case {case} records simulated by sources {source}")
                })?),
                None => anyhow::bail!(
                    "--resume: the rows of case {case} were measured on records simulated by sources \
                     {source}, and the cache no longer holds them to compare with this build's \
                     ({}); run without --resume (or another --out) to start afresh",
                    seakeep::build_info::SIMULATOR_SOURCE
                ),
            },
            (None, None) => anyhow::bail!(
                "--resume: run.json names no records for case {case}, whose rows it holds"
            ),
        };
        if let Some(saved) = saved {
            anyhow::ensure!(
                saved == now,
                "--resume: the rows of case {case} were measured on other records (sha256 {saved}) \
                 than this build simulates ({now}): the simulator makes other numbers now; run \
                 without --resume (or another --out) to start afresh"
            );
        }
        self.run.records.insert(case, now.to_string());
        Ok(())
    }

    /// Whether the training of `model` (trial `trial`, case `case`) has a row for each of `responses`.
    pub fn done(&self, case: u8, model: &str, trial: usize, responses: &[&str]) -> bool {
        responses.iter().all(|r| {
            self.rows.iter().any(|row| {
                row.result.case == case
                    && row.model == model
                    && row.result.trial == trial
                    && row.result.response == *r
            })
        })
    }

    /// The revision whose build measured the rows (the last run's): what the report names, also when
    /// a later build writes it from the saved run (`--report-only`).
    pub fn measured_by(&self) -> String {
        self.run
            .revisions
            .last()
            .cloned()
            .unwrap_or_else(|| seakeep::build_info::GIT_REVISION.to_string())
    }

    /// Keeps one training's rows and, for trial 0, its validation curve of each of `responses` (in
    /// the order the training returned them), under `model`.
    pub fn keep(
        &mut self,
        case: u8,
        model: &str,
        trial: usize,
        responses: &[Response],
        rows: Vec<Row>,
        curves: Vec<Curve>,
    ) {
        if trial == 0 {
            for (r, c) in responses.iter().zip(curves) {
                self.curves
                    .entry((case, r.name().to_string()))
                    .or_default()
                    .push((model.to_string(), c));
            }
        }
        self.rows.extend(rows);
    }

    /// Everything so far, to `out`: results.csv, curves.csv and run.json (with `seconds` of this run).
    pub fn save(&self, out: &Path, seconds: f64) -> anyhow::Result<()> {
        write_rows(&out.join("results.csv"), &self.rows)?;
        write_curves(&out.join("curves.csv"), &self.curves)?;
        let mut run = self.run.clone();
        run.seconds += seconds;
        write_atomic(
            &out.join("run.json"),
            serde_json::to_string_pretty(&run)?.as_bytes(),
        )?;
        Ok(())
    }
}

const RESULTS_HEADER: &str = "case,response,model,trial,seed,params,epochs,iterations,best_epoch,train_s,cpu_s,rel_l2,skill,fluct_rel_l2,mse,trivial_rel_l2,reach_0_1_s,reach_0_05_s,predict_1000_s,error";

pub(super) fn write_rows(path: &Path, rows: &[Row]) -> anyhow::Result<()> {
    let mut s = format!("{RESULTS_HEADER}\n");
    let opt = |v: Option<f64>| v.map(|x| format!("{x:.3}")).unwrap_or_default();
    for r in rows {
        writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{:.2},{:.2},{:.6},{:.6},{:.6},{:.6e},{:.6},{},{},{},{}",
            r.result.case,
            r.result.response,
            r.model,
            r.result.trial,
            r.result.seed,
            r.result.params,
            r.result.epochs,
            r.result.iterations,
            r.result.best_epoch,
            r.result.train_s,
            r.cpu_s,
            r.result.rel_l2,
            r.result.skill,
            r.result.fluct_rel_l2,
            r.result.mse,
            r.result.trivial_rel_l2,
            opt(r.reach_0_1_s),
            opt(r.reach_0_05_s),
            opt(r.result.predict_1000_s),
            r.result
                .error
                .as_deref()
                .unwrap_or("")
                .replace([',', '\n'], ";")
        )?;
    }
    write_atomic(path, s.as_bytes()).with_context(|| format!("writing {}", path.display()))
}

/// The rows `write_rows` wrote (values as rounded there).
pub(super) fn read_rows(path: &Path) -> anyhow::Result<Vec<Row>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    anyhow::ensure!(
        lines.next() == Some(RESULTS_HEADER),
        "{}: not the columns this version writes",
        path.display()
    );
    lines
        .enumerate()
        .map(|(i, line)| {
            parse_row(line).with_context(|| format!("{} line {}", path.display(), i + 2))
        })
        .collect()
}

fn parse_row(line: &str) -> anyhow::Result<Row> {
    let c: Vec<&str> = line.split(',').collect();
    anyhow::ensure!(c.len() == 20, "{} columns, not 20", c.len());
    fn num<T: std::str::FromStr>(s: &str, name: &str) -> anyhow::Result<T> {
        s.parse()
            .map_err(|_| anyhow::anyhow!("{name} is not a number: {s:?}"))
    }
    let opt = |s: &str, name: &str| -> anyhow::Result<Option<f64>> {
        if s.is_empty() {
            Ok(None)
        } else {
            num(s, name).map(Some)
        }
    };
    Ok(Row {
        result: TrialResult {
            case: num(c[0], "case")?,
            response: c[1].to_string(),
            trial: num(c[3], "trial")?,
            seed: num(c[4], "seed")?,
            params: num(c[5], "params")?,
            epochs: num(c[6], "epochs")?,
            iterations: num(c[7], "iterations")?,
            best_epoch: num(c[8], "best_epoch")?,
            train_s: num(c[9], "train_s")?,
            rel_l2: num(c[11], "rel_l2")?,
            skill: num(c[12], "skill")?,
            fluct_rel_l2: num(c[13], "fluct_rel_l2")?,
            mse: num(c[14], "mse")?,
            trivial_rel_l2: num(c[15], "trivial_rel_l2")?,
            predict_1000_s: opt(c[18], "predict_1000_s")?,
            error: (!c[19].is_empty()).then(|| c[19].to_string()),
        },
        model: c[2].to_string(),
        cpu_s: num(c[10], "cpu_s")?,
        reach_0_1_s: opt(c[16], "reach_0_1_s")?,
        reach_0_05_s: opt(c[17], "reach_0_05_s")?,
    })
}

const CURVES_HEADER: &str = "case,response,model,clock_s,value";

fn write_curves(path: &Path, curves: &Curves) -> anyhow::Result<()> {
    let mut s = format!("{CURVES_HEADER}\n");
    for ((case, response), series) in curves {
        for (model, curve) in series {
            for (x, y) in curve {
                // full precision: the figures drawn from a resumed run are those of the first
                writeln!(s, "{case},{response},{model},{x:e},{y:e}")?;
            }
        }
    }
    write_atomic(path, s.as_bytes()).with_context(|| format!("writing {}", path.display()))
}

fn read_curves(path: &Path) -> anyhow::Result<Curves> {
    let mut curves = Curves::new();
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(curves); // a run saved before its first curve
    };
    let mut lines = text.lines();
    anyhow::ensure!(
        lines.next() == Some(CURVES_HEADER),
        "{}: not the columns this version writes",
        path.display()
    );
    for (i, line) in lines.enumerate() {
        let c: Vec<&str> = line.split(',').collect();
        let parsed = (c.len() == 5)
            .then(|| Some((c[0].parse().ok()?, c[3].parse().ok()?, c[4].parse().ok()?)))
            .flatten();
        let Some((case, x, y)) = parsed else {
            anyhow::bail!(
                "{} line {}: not a curve point: {line:?}",
                path.display(),
                i + 2
            );
        };
        let series = curves.entry((case, c[1].to_string())).or_default();
        match series.last_mut() {
            Some((model, curve)) if model == c[2] => curve.push((x, y)),
            _ => series.push((c[2].to_string(), vec![(x, y)])),
        }
    }
    Ok(curves)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn args(out: PathBuf) -> AccuracyArgs {
        use clap::Parser;
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            a: AccuracyArgs,
        }
        let mut a = Cli::parse_from(["x", "--budget-s", "30", "--resume"]).a;
        a.out = out;
        a
    }

    fn row(case: u8, response: &str, model: &str, trial: usize, error: Option<&str>) -> Row {
        Row {
            result: TrialResult {
                case,
                response: response.into(),
                trial,
                seed: trial as u64,
                params: 418273,
                epochs: 16,
                iterations: 1750,
                best_epoch: 15,
                train_s: 151.25,
                mse: 1.25e-3,
                rel_l2: 0.037_9,
                trivial_rel_l2: 1.004_1,
                skill: 0.998_6,
                fluct_rel_l2: f64::NAN,
                predict_1000_s: (trial == 0).then_some(4.19),
                error: error.map(String::from),
            },
            model: model.into(),
            cpu_s: 302.5,
            reach_0_1_s: Some(14.0),
            reach_0_05_s: None,
        }
    }

    #[test]
    fn rows_read_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("results.csv");
        let rows = vec![
            row(2, "heave", "fno", 0, None),
            row(7, "surge", "fno (multi)", 1, Some("diverged, at epoch 3")),
        ];
        write_rows(&path, &rows).unwrap();
        let back = read_rows(&path).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back[0].result.rel_l2, 0.0379);
        assert_eq!(back[0].result.mse, 1.25e-3);
        assert!(back[0].result.fluct_rel_l2.is_nan());
        assert_eq!(back[0].reach_0_1_s, Some(14.0));
        assert_eq!(back[0].reach_0_05_s, None);
        assert_eq!(back[1].model, "fno (multi)");
        assert_eq!(back[1].result.predict_1000_s, None);
        assert_eq!(
            back[1].result.error.as_deref(),
            Some("diverged; at epoch 3")
        );
        // and what it reads writes the same file again
        let again = dir.path().join("again.csv");
        write_rows(&again, &back).unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            std::fs::read_to_string(&again).unwrap()
        );
    }

    #[test]
    fn a_resumed_run_keeps_what_succeeded_and_refuses_other_settings() {
        let dir = tempfile::tempdir().unwrap();
        let a = args(dir.path().to_path_buf());
        // nothing saved: a fresh run even with --resume
        let mut s = State::start(&a).unwrap();
        assert!(s.rows.is_empty() && s.run.runs == 1);
        s.rows = vec![
            row(2, "heave", "fno", 0, None),
            row(2, "heave", "fno", 1, Some("diverged")),
            row(2, "heave", "fno (multi)", 0, None),
            row(2, "pitch", "fno (multi)", 0, None),
        ];
        s.curves.insert(
            (2, "heave".into()),
            vec![
                ("fno".into(), vec![(1.5, 0.3), (3.0, 0.1)]),
                ("linear".into(), vec![(0.25, 0.0982)]),
            ],
        );
        s.save(dir.path(), 100.0).unwrap();

        let back = State::start(&a).unwrap();
        assert_eq!(back.run.runs, 2);
        assert_eq!(back.run.seconds, 100.0);
        assert!(back.done(2, "fno", 0, &["heave"]));
        assert!(
            !back.done(2, "fno", 1, &["heave"]),
            "a failed training is trained again"
        );
        assert!(back.done(2, "fno (multi)", 0, &["heave", "pitch"]));
        assert!(!back.done(2, "fno (multi)", 0, &["heave", "pitch", "surge"]));
        assert!(!back.done(7, "fno", 0, &["heave"]));
        assert_eq!(back.curves, s.curves);

        let mut other = args(dir.path().to_path_buf());
        other.budget_s = 60.0;
        let e = State::start(&other).err().unwrap().to_string();
        assert!(
            e.contains("budget_s: 30.0 in the saved run, 60.0 now"),
            "{e}"
        );
        // without --resume the saved run is not read
        other.resume = false;
        assert!(State::start(&other).unwrap().rows.is_empty());

        // a report written from the saved run is not one of its runs: neither its count nor its
        // builds change
        let mut saved = State::start(&a).unwrap();
        saved.run.revisions = vec!["measured-here".into()];
        saved.run.simulator_sources = vec!["simulated-here".into()];
        saved.save(dir.path(), 100.0).unwrap();
        let mut report = args(dir.path().to_path_buf());
        report.report_only = true;
        let r = State::start(&report).unwrap();
        assert_eq!(r.run.runs, saved.run.runs);
        assert_eq!(r.run.revisions, ["measured-here"]);
        assert_eq!(
            r.measured_by(),
            "measured-here",
            "the report names the measuring build"
        );
        assert_eq!(r.run.simulator_sources, ["simulated-here"]);
        assert_eq!(
            r.rows.len(),
            3,
            "the succeeded rows, as a resume keeps them"
        );
    }

    #[test]
    fn a_resumed_run_carries_on_a_case_only_on_the_same_records() {
        let dir = tempfile::tempdir().unwrap();
        let a = args(dir.path().to_path_buf());
        let mut s = State::start(&a).unwrap();
        let never = |_: &str| -> Option<anyhow::Result<String>> { panic!("not a legacy run") };
        s.check_records(2, "d2", never).unwrap();
        s.rows = vec![row(2, "heave", "fno", 0, None)];
        s.save(dir.path(), 1.0).unwrap();

        let mut back = State::start(&a).unwrap();
        assert_eq!(back.run.records.get(&2).map(String::as_str), Some("d2"));
        back.check_records(2, "d2", never).unwrap();
        let e = back
            .check_records(2, "other", never)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("case 2 were measured on other records (sha256 d2)"),
            "{e}"
        );
        // a case without rows takes whatever records it has
        back.check_records(7, "d7", never).unwrap();

        // run.json of a version that saved only the simulator's sources, among the settings
        let path = dir.path().join("run.json");
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        v.as_object_mut().unwrap().remove("records");
        v.as_object_mut().unwrap().remove("simulator_sources");
        v["settings"]["simulator_source"] = "0123456789abcdef".into();
        std::fs::write(&path, v.to_string()).unwrap();
        let legacy = || State::start(&a).unwrap();
        let mut l = legacy();
        assert_eq!(l.run.simulator_sources[0], "0123456789abcdef");
        let asked = std::cell::Cell::new(false);
        l.check_records(2, "d2", |source| {
            assert_eq!(source, "0123456789abcdef");
            asked.set(true);
            Some(Ok("d2".into()))
        })
        .unwrap();
        assert!(
            asked.get(),
            "the legacy run's records are looked up by its sources"
        );
        assert_eq!(l.run.records.get(&2).map(String::as_str), Some("d2"));
        let e = legacy()
            .check_records(2, "d2", |_| Some(Ok("changed".into())))
            .unwrap_err()
            .to_string();
        assert!(e.contains("other records (sha256 changed)"), "{e}");
        let e = legacy()
            .check_records(2, "d2", |_| None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("the cache no longer holds them"), "{e}");
    }
}
