//! What `seakeep bench paper` writes: `results.csv` (one row per trained trial), `summary.csv` (mean and
//! standard deviation over trials per case, response and kind, with the paper's surge figures beside
//! ours), `figures/` (prediction against truth with the pointwise error for representative test
//! records, validation-loss curves) and `report.md`, which puts it together with a reading of the
//! paper's observations computed from the numbers.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;

use super::peers::PeerReport;
use super::published::{surge_mse, surge_train_s};
use super::{test_records, CaseData, Curve, PaperArgs, TrialRow};
use seakeep::bench::paper::{best_kind, failed, grouped, kinds, ok_rows, reading, stat, Groups};
use seakeep::bench::{mean, mean_std, stat as stat_of, Metric};
use seakeep::dataset::Response;
use seakeep::figures::{self, Panel, Series};
use seakeep::operators::{self, TrainedModel};

pub struct Meta {
    pub command: String,
    pub args: PaperArgs,
    pub budget_scale: f64,
    pub seconds: f64,
    pub load_before: String,
    pub load_after: String,
}

fn figure_name(case: u8, response: Response, what: &str) -> String {
    format!("case{case}-{}-{what}.svg", response.name())
}

/// Prediction against truth for the first `records` test records, and the validation-loss curves.
pub fn case_figures(
    out: &Path,
    d: &CaseData,
    models: &[(String, TrainedModel)],
    curves: &[(String, Curve)],
    records: usize,
) -> anyhow::Result<()> {
    let ds = &d.ds;
    let truth_all = &ds.responses[&d.response];
    let unit = d.response.unit();
    let varying = d.case >= 6;
    for &i in test_records(ds).iter().take(records) {
        let truth = ds.row(truth_all, i);
        let t = ds.t.clone();
        let f64s = |v: &[f32]| v.iter().map(|x| *x as f64).collect::<Vec<_>>();
        let mut motion = vec![Series::new("truth", t.clone(), f64s(truth)).color("#000000")];
        let mut error = Vec::new();
        for (k, (kind, model)) in models.iter().enumerate() {
            let ic = &ds.ic[i * 6..i * 6 + 6];
            let prefix = &truth[..model.prefix_len()];
            let pred = operators::predict_with_prefix(
                model,
                ds.row(&ds.eta, i),
                1,
                varying.then_some(ic),
                (!prefix.is_empty()).then_some(prefix),
            )?;
            let color = figures::PALETTE[k % figures::PALETTE.len()];
            motion.push(Series::new(kind.clone(), t.clone(), f64s(&pred)).color(color));
            let err: Vec<f64> = pred
                .iter()
                .zip(truth)
                .map(|(p, y)| (p - y) as f64)
                .collect();
            error.push(Series::new(kind.clone(), t.clone(), err).color(color));
        }
        let title = format!(
            "Case {}, {}, test record {i} (Hs {} m, Tz {} s)",
            d.case,
            d.response.name(),
            ds.hs[i],
            ds.tz[i]
        );
        let panels = [
            Panel {
                title,
                x_label: "t (s)".into(),
                y_label: format!("{} ({unit})", d.response.name()),
                series: motion,
                log_y: false,
            },
            Panel {
                title: "Pointwise error, prediction − truth".into(),
                x_label: "t (s)".into(),
                y_label: format!("error ({unit})"),
                series: error,
                log_y: false,
            },
        ];
        let name = figure_name(d.case, d.response, &format!("record{i}"));
        std::fs::write(
            out.join("figures").join(name),
            figures::svg(&panels, 1100.0, 340.0),
        )?;
    }
    let loss = Panel {
        title: format!(
            "Case {}, {}: validation loss (normalised MSE), trial 0",
            d.case,
            d.response.name()
        ),
        x_label: "epoch".into(),
        y_label: "validation MSE".into(),
        series: curves
            .iter()
            .map(|(kind, c)| {
                Series::new(
                    kind.clone(),
                    c.iter().map(|p| p.0 as f64).collect(),
                    c.iter().map(|p| p.2).collect(),
                )
            })
            .collect(),
        log_y: true,
    };
    let name = figure_name(d.case, d.response, "loss");
    std::fs::write(
        out.join("figures").join(name),
        figures::svg(&[loss], 1100.0, 380.0),
    )?;
    Ok(())
}

fn sci(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2e}")
    } else {
        "–".into()
    }
}

fn pm(ms: Option<(f64, f64)>) -> String {
    ms.map(|(m, s)| format!("{} ± {}", sci(m), sci(s)))
        .unwrap_or_else(|| "–".into())
}

fn secs(v: f64) -> String {
    if !v.is_finite() {
        "–".into()
    } else if v >= 100.0 {
        let s = format!("{:.0}", v);
        // thousands separators, as the paper prints them
        let mut out = String::new();
        for (k, ch) in s.chars().enumerate() {
            if k > 0 && (s.len() - k) % 3 == 0 {
                out.push(',');
            }
            out.push(ch);
        }
        out
    } else {
        format!("{v:.1}")
    }
}

/// What the sections of `report.md` are written from.
struct Sections<'a> {
    meta: &'a Meta,
    data: &'a [CaseData],
    rows: &'a [TrialRow],
    g: Groups<'a>,
    /// The cases and responses of the data in the order run (responses in the paper's order).
    cases: Vec<u8>,
    responses: Vec<Response>,
    /// The kinds in the order run.
    kinds: Vec<String>,
}

impl<'a> Sections<'a> {
    fn new(meta: &'a Meta, data: &'a [CaseData], rows: &'a [TrialRow]) -> Self {
        let g = grouped(rows);
        let cases: Vec<u8> = {
            let mut c: Vec<u8> = data.iter().map(|d| d.case).collect();
            c.dedup();
            c
        };
        let mut responses: Vec<Response> = data.iter().map(|d| d.response).collect();
        responses.sort_by_key(|r| r.name());
        responses.dedup();
        let order = [
            Response::Heave,
            Response::Pitch,
            Response::Tension,
            Response::Surge,
        ];
        let responses: Vec<Response> = order
            .into_iter()
            .filter(|r| responses.contains(r))
            .collect();
        Sections {
            meta,
            data,
            rows,
            g,
            cases,
            responses,
            kinds: kinds(rows),
        }
    }
}

pub fn write(
    out: &Path,
    meta: &Meta,
    data: &[CaseData],
    rows: &[TrialRow],
    peer: Option<&PeerReport>,
) -> anyhow::Result<()> {
    write_csvs(out, rows)?;
    let c = Sections::new(meta, data, rows);
    let mut md = String::new();
    header(&mut md, &c);
    data_table(&mut md, &c);
    accuracy_tables(&mut md, &c);
    skill_tables(&mut md, &c);
    predictability_table(&mut md, &c);
    notes_and_failures(&mut md, &c);
    surge_beside_paper(&mut md, &c);
    time_table(&mut md, &c);
    if let Some(p) = peer {
        let _ = writeln!(md, "{}", p.markdown());
    }
    reading_section(&mut md, &c);
    figure_links(&mut md, &c);
    std::fs::write(out.join("report.md"), md).context("writing report.md")?;
    Ok(())
}

/// The title, the command, the build, the machine and the scale of the run.
fn header(md: &mut String, s: &Sections) {
    let (meta, a) = (s.meta, &s.meta.args);
    let _ = writeln!(md, "# The paper's study, reproduced with seakeep\n");
    let _ = writeln!(
        md,
        "Cao et al. (2023), *Deep neural operators can predict the real-time response of floating offshore \
         structures under irregular waves*: every model kind trained on the paper's cases with its paper \
         preset, evaluated on the held-out sea state. Generated by `seakeep bench paper`.\n"
    );
    let _ = writeln!(md, "- Command: `{}`", meta.command);
    let _ = writeln!(
        md,
        "- Commit: `{}` (seakeep {}, libtorch {})",
        seakeep::build_info::GIT_REVISION,
        seakeep::build_info::VERSION,
        seakeep::build_info::LIBTORCH_VERSION
    );
    let _ = writeln!(md, "- Machine: {}", machine());
    let _ = writeln!(
        md,
        "- Wall time {:.0} s; load average before `{}`, after `{}` (the machine is shared)",
        meta.seconds,
        meta.load_before.trim(),
        meta.load_after.trim()
    );
    let _ = writeln!(
        md,
        "- Scale: {} of each case's records (at least {} validation and {} test records), {} of each \
         preset's epochs or iterations{}; {} trial(s) per model (seeds {}..{}); {} libtorch threads.\n",
        a.scale,
        a.min_eval,
        a.min_eval,
        meta.budget_scale,
        match (a.max_train_s, a.max_train_cpu_s) {
            (Some(s), _) => format!(", and at most {s} s of training each"),
            (None, Some(s)) => format!(
                ", and at most {s} CPU seconds of training each (user + system time of the process, \
                 which other processes' load does not shrink)"
            ),
            (None, None) => String::new(),
        },
        a.trials,
        a.seed,
        a.seed + a.trials as u64 - 1,
        a.threads
    );
    if a.max_train_s.is_some()
        || a.max_train_cpu_s.is_some()
        || a.scale < 1.0
        || meta.budget_scale < 1.0
    {
        let _ = writeln!(
            md,
            "**This is a reduced study.** With fewer records and a capped training budget the models are \
             far from converged, and the slow kinds (deeponet-history, GRU 2×200, WNO) are hit hardest \
             by an equal time cap. Read the accuracy as *what each kind learns in the same short time*, \
             not as the paper's converged accuracy; the full-scale command is in the README.\n"
        );
    }
}

/// The case datasets: record counts, sea states and simulation time.
fn data_table(md: &mut String, s: &Sections) {
    let data = s.data;
    // datasets
    let _ = writeln!(md, "## Data\n");
    let _ = writeln!(
        md,
        "| case | response | train / validation / test records | sea states | simulated in (s) |\n|---|---|---|---|---|"
    );
    for d in data {
        let _ = writeln!(
            md,
            "| {} | {} | {} / {} / {} | {} | {}{} |",
            d.case,
            d.response.name(),
            d.sizes[0],
            d.sizes[1],
            d.sizes[2],
            d.sea_states,
            secs(d.sim_seconds),
            if d.cached { " (cached)" } else { "" }
        );
    }
    let _ = writeln!(
        md,
        "\nRecords are 200 s at 0.2 s (1,000 points) from seakeep's simulator (`docs/simulator.md`), not \
         OrcaFlex; test records come from the held-out sea state of each case.\n"
    );
}

/// The heading of a response's table of kinds by case.
fn kind_by_case_head(md: &mut String, response: &str, cases: &[u8]) {
    let _ = writeln!(md, "### {response}\n");
    let header: Vec<String> = cases.iter().map(|c| format!("case {c}")).collect();
    let _ = writeln!(md, "| kind | {} |", header.join(" | "));
    let _ = writeln!(md, "|---|{}", "---|".repeat(cases.len()));
}

/// Test MSE (and relative L2) per kind and case, one table per response, the best kind in bold.
fn accuracy_tables(md: &mut String, s: &Sections) {
    let (g, cases, kinds, responses) = (&s.g, &s.cases, &s.kinds, &s.responses);
    // accuracy
    let _ = writeln!(md, "## Test accuracy\n");
    let _ = writeln!(
        md,
        "Test MSE in physical units (m² for surge and heave, deg² for pitch, kN² for tension), mean ± \
         sample standard deviation over the trials, and in brackets the mean relative L2 error. \
         `trivial` is the training split's mean response at each time point, the floor any model must \
         beat. Bold: the best of the column by the paper's metric (MSE; relative L2 for tension), which the \
         reading below uses too.\n"
    );
    for r in responses.iter() {
        let rn = r.name();
        kind_by_case_head(md, rn, cases);
        let best: Vec<Option<String>> = cases
            .iter()
            .map(|&c| {
                best_kind(
                    g,
                    c,
                    rn,
                    &kinds.iter().map(String::as_str).collect::<Vec<_>>(),
                )
            })
            .collect();
        for k in kinds.iter() {
            let cells: Vec<String> = cases
                .iter()
                .zip(&best)
                .map(|(&c, b)| {
                    let mse = stat(g, c, rn, k, Metric::Mse);
                    let rel = stat(g, c, rn, k, Metric::RelL2);
                    let failed = failed(g, c, rn, k);
                    let mut s = match (mse, rel) {
                        (Some(m), Some(l)) => format!("{} ({:.2})", pm(Some(m)), l.0),
                        _ => "–".into(),
                    };
                    if b.as_deref() == Some(k.as_str()) {
                        s = format!("**{s}**");
                    }
                    if failed > 0 {
                        s.push_str(&format!(" ({failed} failed)"));
                    }
                    s
                })
                .collect();
            let _ = writeln!(md, "| {k} | {} |", cells.join(" | "));
        }
        let trivial: Vec<String> = cases
            .iter()
            .map(|&c| {
                let all: Vec<f64> = kinds
                    .iter()
                    .flat_map(|k| ok_rows(g, c, rn, k))
                    .map(|r| r.trivial_mse)
                    .collect();
                sci(mean_std(&all).map(|m| m.0).unwrap_or(f64::NAN))
            })
            .collect();
        let _ = writeln!(md, "| trivial | {} |\n", trivial.join(" | "));
    }
}

/// Skill and fluctuation relative L2 per kind and case, one table per response.
fn skill_tables(md: &mut String, s: &Sections) {
    let (g, cases, kinds, responses) = (&s.g, &s.cases, &s.kinds, &s.responses);
    // skill and fluctuation error
    let _ = writeln!(md, "## Skill and fluctuation error\n");
    let _ = writeln!(
        md,
        "Skill = 1 − MSE / MSE of the trivial predictor (0: no better than the training mean at each \
         time step; 1: exact), and in brackets the relative L2 error of the fluctuation about each \
         record's own time mean (truth and prediction alike), which, unlike the relative L2 above, is \
         not flattered by a large mean such as tension's pretension. Means over the trials; `linear` is \
         the classical ridge-regression filter, the floor a neural operator should beat.\n"
    );
    for r in responses.iter() {
        let rn = r.name();
        kind_by_case_head(md, rn, cases);
        for k in kinds.iter() {
            let cells: Vec<String> = cases
                .iter()
                .map(|&c| {
                    match (
                        stat(g, c, rn, k, Metric::Skill),
                        stat(g, c, rn, k, Metric::FluctRelL2),
                    ) {
                        (Some(s), Some(f)) => format!("{:.3} ({:.3})", s.0, f.0),
                        _ => "–".into(),
                    }
                })
                .collect();
            let _ = writeln!(md, "| {k} | {} |", cells.join(" | "));
        }
        let _ = writeln!(md);
    }
}

/// What a linear filter explains of each case's response.
fn predictability_table(md: &mut String, s: &Sections) {
    let data = s.data;
    // predictability
    let _ = writeln!(md, "## Predictability\n");
    let _ = writeln!(
        md,
        "What a linear filter of the wave record (and the initial conditions) explains of each response \
         on records it was not fitted on (`operators::linear::predictability`: fitted on the training \
         split, scored on validation + test): R² (1 − SSE / SST about the held-out mean), the filter's \
         relative L2 and skill, and the trivial predictor's MSE and relative L2.\n"
    );
    let _ = writeln!(
        md,
        "| case | response | R² | linear rel. L2 | linear skill | trivial MSE | trivial rel. L2 | records used |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    for d in data {
        match &d.predictability {
            Ok(p) => {
                let _ = writeln!(
                    md,
                    "| {} | {} | {:.3} | {:.3} | {:.3} | {} | {:.3} | {} of {} |",
                    d.case,
                    d.response.name(),
                    p.explained_variance,
                    p.linear_rel_l2,
                    p.linear_skill,
                    sci(p.trivial_mse),
                    p.trivial_rel_l2,
                    p.records_used,
                    p.records_total
                );
            }
            Err(e) => {
                let _ = writeln!(
                    md,
                    "| {} | {} | – | – | – | – | – | {e} |",
                    d.case,
                    d.response.name()
                );
            }
        }
    }
    let _ = writeln!(md);
}

/// The presets changed to fit a scaled case, and the failed trials.
fn notes_and_failures(md: &mut String, s: &Sections) {
    let rows = s.rows;

    let mut notes: Vec<String> = rows
        .iter()
        .filter_map(|r| {
            r.note.as_ref().map(|n| {
                format!(
                    "case {} {} {}: {n}",
                    r.result.case, r.result.response, r.kind
                )
            })
        })
        .collect();
    notes.dedup();
    let mut errors: Vec<String> = rows
        .iter()
        .filter_map(|r| {
            r.result.error.as_ref().map(|e| {
                format!(
                    "case {} {} {}: {e}",
                    r.result.case, r.result.response, r.kind
                )
            })
        })
        .collect();
    errors.dedup();
    if !notes.is_empty() || !errors.is_empty() {
        let _ = writeln!(
            md,
            "Changes to the presets and failures:
"
        );
        for n in notes.iter().chain(&errors) {
            let _ = writeln!(md, "- {n}");
        }
        let _ = writeln!(md);
    }
}

/// Surge test MSE beside the paper's table S1.
fn surge_beside_paper(md: &mut String, s: &Sections) {
    let (g, cases, kinds, responses) = (&s.g, &s.cases, &s.kinds, &s.responses);
    // surge against the paper
    if responses.contains(&Response::Surge) {
        let _ = writeln!(md, "## Surge beside the paper (its table S1)\n");
        let _ = writeln!(
            md,
            "The paper's surge test MSE (mean ± std over three trials) and ours. The paper does not say \
             whether its MSE is in metres² or on normalised data, and its data come from OrcaFlex with \
             its own platform model, so compare orders and rankings rather than digits.\n"
        );
        let header: Vec<String> = cases
            .iter()
            .map(|c| format!("case {c}: paper | case {c}: seakeep"))
            .collect();
        let _ = writeln!(md, "| kind | {} |", header.join(" | "));
        let _ = writeln!(md, "|---|{}", "---|---|".repeat(cases.len()));
        for k in kinds.iter() {
            let cells: Vec<String> = cases
                .iter()
                .map(|&c| {
                    format!(
                        "{} | {}",
                        pm(surge_mse(k, c)),
                        pm(stat(g, c, "surge", k, Metric::Mse))
                    )
                })
                .collect();
            let _ = writeln!(md, "| {k} | {} |", cells.join(" | "));
        }
        let _ = writeln!(md);
    }
}

/// Training and prediction time per case and kind, with the paper's table S10.
fn time_table(md: &mut String, s: &Sections) {
    let (g, cases, kinds, responses) = (&s.g, &s.cases, &s.kinds, &s.responses);
    // time
    let _ = writeln!(md, "## Training and prediction time\n");
    let _ = writeln!(
        md,
        "Per kind and case for surge (the response the paper times): our training time in this run \
         (scaled data and budget), the budget reached (epochs / iterations; * = stopped by the time cap), \
         the training throughput, the time the paper's full budget on the full case would take on this \
         machine at that throughput (a projection: throughput changes with batch size), the paper's \
         published training time (its table S10; its hardware, not stated beyond 40 threads for OrcaFlex), and the \
         wall time to predict 1,000 records.\n"
    );
    let time_response = if responses.contains(&Response::Surge) {
        "surge"
    } else {
        responses.first().map(|r| r.name()).unwrap_or("heave")
    };
    let _ = writeln!(
        md,
        "| case | kind | paper budget | reached | train (s) | records/s | projected full (s) | paper (s) | predict 1,000 (s) |\n|---|---|---|---|---|---|---|---|---|"
    );
    for &c in cases.iter() {
        for k in kinds.iter() {
            let rs = ok_rows(g, c, time_response, k);
            let Some(first) = rs.first() else { continue };
            let m = |metric| mean(&rs, metric);
            let capped = rs.iter().any(|r| r.capped);
            let _ = writeln!(
                md,
                "| {c} | {k} | {} | {:.0} ep / {:.0} it{} | {} | {} | {} | {} | {} |",
                first.paper_budget,
                m(Metric::Epochs),
                m(Metric::Iterations),
                if capped { "*" } else { "" },
                secs(m(Metric::TrainS)),
                secs(m(Metric::RecordsPerS)),
                secs(m(Metric::ProjectedFullS)),
                if time_response == "surge" {
                    surge_train_s(k, c).map(secs).unwrap_or_else(|| "–".into())
                } else {
                    "–".into()
                },
                first
                    .result
                    .predict_1000_s
                    .map(|s| format!("{s:.2}"))
                    .unwrap_or_else(|| "–".into()),
            );
        }
    }
    let _ = writeln!(md);
}

/// The paper's four headline observations checked against the run.
fn reading_section(md: &mut String, s: &Sections) {
    let _ = writeln!(md, "## Reading: the paper's observations on our data\n");
    let names: Vec<&str> = s.responses.iter().map(|r| r.name()).collect();
    for line in reading(&s.g, &s.cases, &names) {
        let _ = writeln!(md, "- {line}");
    }
    let _ = writeln!(md);
}

/// Links to the figures of each case and response, the first record shown.
fn figure_links(md: &mut String, s: &Sections) {
    let (data, a) = (s.data, &s.meta.args);
    let _ = writeln!(md, "## Figures\n");
    let _ = writeln!(
        md,
        "Prediction against truth (trial 0 of every kind) and the pointwise error for the first test \
         records of each case, as in the paper's Fig. 6, 8 and 10-17, and the validation-loss curves.\n"
    );
    for d in data {
        let mut links = vec![format!(
            "[loss](figures/{})",
            figure_name(d.case, d.response, "loss")
        )];
        for &i in test_records(&d.ds).iter().take(a.figure_records) {
            links.push(format!(
                "[record {i}](figures/{})",
                figure_name(d.case, d.response, &format!("record{i}"))
            ));
        }
        let _ = writeln!(
            md,
            "- case {} {}: {}",
            d.case,
            d.response.name(),
            links.join(", ")
        );
    }
    if let Some(d) = data.first() {
        if let Some(&i) = test_records(&d.ds).first() {
            let _ = writeln!(
                md,
                "\n![case {} {} record {i}](figures/{})",
                d.case,
                d.response.name(),
                figure_name(d.case, d.response, &format!("record{i}"))
            );
        }
    }
    let _ = writeln!(
        md,
        "\nEvery trial's numbers: [results.csv](results.csv); means and standard deviations with the \
         paper's surge figures: [summary.csv](summary.csv)."
    );
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(0);
    let mem = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("MemTotal"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map(|kb| format!(", {:.0} GiB", kb / 1048576.0))
        .unwrap_or_default();
    format!("{cpu}, {cores} cores{mem}, {}", std::env::consts::OS)
}

fn write_csvs(out: &Path, rows: &[TrialRow]) -> anyhow::Result<()> {
    let mut csv = String::from(
        "case,response,kind,trial,seed,params,n_train,n_test,paper_budget,epochs,iterations,capped,best_epoch,\
         train_s,records_per_s,projected_full_s,mse,rel_l2,trivial_mse,predict_1000_s,note,error,\
         trivial_rel_l2,skill,fluct_rel_l2\n",
    );
    for r in rows {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{:.3},{:.1},{:.0},{:e},{:e},{:e},{},{},{},{:e},{:.6},{:e}",
            r.result.case,
            r.result.response,
            r.kind,
            r.result.trial,
            r.result.seed,
            r.result.params,
            r.n_train,
            r.n_test,
            r.paper_budget,
            r.result.epochs,
            r.result.iterations,
            r.capped,
            r.result.best_epoch,
            r.result.train_s,
            r.records_per_s,
            r.projected_full_s,
            r.result.mse,
            r.result.rel_l2,
            r.trivial_mse,
            r.result.predict_1000_s
                .map(|s| format!("{s:.3}"))
                .unwrap_or_default(),
            r.note.as_deref().unwrap_or("").replace([',', '\n'], ";"),
            r.result.error.as_deref().unwrap_or("").replace([',', '\n'], ";"),
            r.result.trivial_rel_l2,
            r.result.skill,
            r.result.fluct_rel_l2,
        );
    }
    std::fs::write(out.join("results.csv"), csv)?;
    let mut sum = String::from(
        "case,response,kind,trials,failed,mse_mean,mse_std,rel_l2_mean,rel_l2_std,train_s_mean,epochs_mean,\
         iterations_mean,capped_trials,projected_full_s,predict_1000_s,paper_mse_mean,paper_mse_std,paper_train_s,\
         skill_mean,fluct_rel_l2_mean\n",
    );
    for ((case, response, kind), group) in grouped(rows) {
        let ok: Vec<&TrialRow> = group
            .iter()
            .copied()
            .filter(|r| r.result.error.is_none())
            .collect();
        let (mm, msd) = stat_of(&ok, Metric::Mse).unwrap_or((f64::NAN, f64::NAN));
        let (rm, rsd) = stat_of(&ok, Metric::RelL2).unwrap_or((f64::NAN, f64::NAN));
        let mean = |metric| mean(&ok, metric);
        let paper = (response == "surge")
            .then(|| surge_mse(&kind, case))
            .flatten();
        let paper_t = (response == "surge")
            .then(|| surge_train_s(&kind, case))
            .flatten();
        let _ = writeln!(
            sum,
            "{case},{response},{kind},{},{},{mm:e},{msd:e},{rm:e},{rsd:e},{:.3},{:.1},{:.1},{},{:.0},{},{},{},{},{:.6},{:e}",
            group.len(),
            group.len() - ok.len(),
            mean(Metric::TrainS),
            mean(Metric::Epochs),
            mean(Metric::Iterations),
            ok.iter().filter(|r| r.capped).count(),
            mean(Metric::ProjectedFullS),
            group
                .first()
                .and_then(|r| r.result.predict_1000_s)
                .map(|s| format!("{s:.3}"))
                .unwrap_or_default(),
            paper.map(|p| format!("{:e}", p.0)).unwrap_or_default(),
            paper.map(|p| format!("{:e}", p.1)).unwrap_or_default(),
            paper_t.map(|p| format!("{p}")).unwrap_or_default(),
            mean(Metric::Skill),
            mean(Metric::FluctRelL2),
        );
    }
    std::fs::write(out.join("summary.csv"), sum)?;
    Ok(())
}
