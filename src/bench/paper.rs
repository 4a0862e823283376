//! The paper bench's rows and what its report computes from them: rows grouped per (case, response,
//! kind), the best kind of a cell by the paper's metric, and the check of the paper's four headline
//! observations (Cao et al. 2023) against a run's means.

use std::collections::BTreeMap;

use super::{Measured, Metric, TrialResult};

/// The vanilla forms the paper compares first (its Fig. 5): DeepONet, FNO, WNO and GRU.
pub const VANILLA: [&str; 4] = ["deeponet", "fno", "wno", "gru"];
/// The neural operators of the paper: every kind but the GRU and `linear`, in `operators::KINDS` order.
pub fn neural_operators() -> Vec<&'static str> {
    crate::operators::KINDS
        .into_iter()
        .filter(|k| !["gru", "linear"].contains(k))
        .collect()
}

/// One trained trial.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct TrialRow {
    #[serde(flatten)]
    pub result: TrialResult,
    pub kind: String,
    pub n_train: usize,
    pub n_test: usize,
    /// The preset's budget at full scale, e.g. "epochs 300" or "iterations 100000".
    pub paper_budget: String,
    /// True when --max-train-s stopped training before the scaled budget.
    pub capped: bool,
    pub records_per_s: f64,
    /// Training time at the paper's full data and budget, extrapolated from this run's rate.
    pub projected_full_s: f64,
    pub trivial_mse: f64,
    /// A change to the preset this run needed (e.g. fewer POD modes than the paper's on a scaled case).
    pub note: Option<String>,
}

impl Measured for TrialRow {
    fn value(&self, metric: Metric) -> f64 {
        match metric {
            Metric::TrivialMse => self.trivial_mse,
            Metric::RecordsPerS => self.records_per_s,
            Metric::ProjectedFullS => self.projected_full_s,
            _ => self.result.value(metric).unwrap_or(f64::NAN),
        }
    }
    fn failed(&self) -> bool {
        self.result.error.is_some()
    }
}
/// Rows per (case, response, kind), each cell's rows in the order given.
pub type Groups<'a> = BTreeMap<(u8, String, String), Vec<&'a TrialRow>>;

/// Rows grouped by (case, response, kind).
pub fn grouped(rows: &[TrialRow]) -> Groups<'_> {
    let mut out: Groups = BTreeMap::new();
    for r in rows {
        out.entry((r.result.case, r.result.response.clone(), r.kind.clone()))
            .or_default()
            .push(r);
    }
    out
}

/// The kinds of the rows in first-seen order.
pub fn kinds(rows: &[TrialRow]) -> Vec<String> {
    let mut kinds: Vec<String> = Vec::new();
    for r in rows {
        if !kinds.contains(&r.kind) {
            kinds.push(r.kind.clone());
        }
    }
    kinds
}

/// How many trials of one cell failed.
pub fn failed(g: &Groups, case: u8, response: &str, kind: &str) -> usize {
    g.get(&(case, response.to_string(), kind.to_string()))
        .map_or(0, |v| v.iter().filter(|r| r.failed()).count())
}

/// The rows of one cell that did not fail.
pub fn ok_rows<'a>(g: &Groups<'a>, case: u8, response: &str, kind: &str) -> Vec<&'a TrialRow> {
    g.get(&(case, response.to_string(), kind.to_string()))
        .map(|v| {
            v.iter()
                .copied()
                .filter(|r| r.result.error.is_none())
                .collect()
        })
        .unwrap_or_default()
}

/// Mean and sample standard deviation of `metric` over one cell's succeeded trials.
pub fn stat(
    g: &Groups,
    case: u8,
    response: &str,
    kind: &str,
    metric: Metric,
) -> Option<(f64, f64)> {
    super::stat(&ok_rows(g, case, response, kind), metric)
}

/// The kind, among `among`, with the best mean of the paper's metric for `response` (the first of
/// equals).
pub fn best_kind(g: &Groups, case: u8, response: &str, among: &[&str]) -> Option<String> {
    let metric = Metric::paper(response);
    let mut best: Option<(f64, &str)> = None;
    for k in among {
        if let Some((m, _)) = stat(g, case, response, k, metric) {
            if best.is_none_or(|(b, _)| metric.better(m, b)) {
                best = Some((m, k));
            }
        }
    }
    best.map(|b| b.1.to_string())
}

/// How far an observation holds: in `hits` of the `of` cells it was tested in.
pub fn verdict(hits: usize, of: usize) -> &'static str {
    if of == 0 {
        "not tested in this run"
    } else if hits == of {
        "holds"
    } else if hits * 3 >= of * 2 {
        "mostly holds"
    } else if hits > 0 {
        "holds only in part"
    } else {
        "does not hold"
    }
}

/// The paper's four headline observations, checked against this run's means (`responses` by name).
pub fn reading(g: &Groups, cases: &[u8], responses: &[&str]) -> Vec<String> {
    let mut lines = Vec::new();
    let names = responses;
    // (1) FNO best among the vanilla forms for the narrow-band responses
    let mut cells = Vec::new();
    for &c in cases {
        for r in names.iter().filter(|r| **r != "surge") {
            if let Some(b) = best_kind(g, c, r, &VANILLA) {
                cells.push((c, *r, b));
            }
        }
    }
    let hits = cells.iter().filter(|x| x.2 == "fno").count();
    let misses: Vec<String> = cells
        .iter()
        .filter(|x| x.2 != "fno")
        .map(|x| format!("case {} {}: {}", x.0, x.1, x.2))
        .collect();
    lines.push(format!(
        "**FNO is the most accurate vanilla operator for the narrow-band responses (heave, pitch, \
         tension)**: {}: FNO is the best of DeepONet, FNO, WNO and GRU by the paper's metric in {hits} of {} case × \
         response cells{}.",
        verdict(hits, cells.len()),
        cells.len(),
        if misses.is_empty() {
            String::new()
        } else {
            format!(" (elsewhere the best is {})", misses.join("; "))
        }
    ));
    // (2) DeepONet with history best for surge
    let neural = neural_operators();
    let all: Vec<&str> = neural.iter().copied().chain(["gru"]).collect();
    let surge: Vec<(u8, String)> = if names.contains(&"surge") {
        cases
            .iter()
            .filter_map(|&c| best_kind(g, c, "surge", &all).map(|b| (c, b)))
            .collect()
    } else {
        vec![]
    };
    let hits = surge.iter().filter(|x| x.1 == "deeponet-history").count();
    lines.push(format!(
        "**DeepONet with history is the most accurate for surge**: {}: it is the best of all kinds in {hits} \
         of {} cases{}.",
        verdict(hits, surge.len()),
        surge.len(),
        if surge.is_empty() {
            String::new()
        } else {
            format!(
                " (best per case: {})",
                surge
                    .iter()
                    .map(|x| format!("case {}: {}", x.0, x.1))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
    ));
    // (3) neural operators ahead of GRU outside case 1 (and 6)
    let mut cells = Vec::new();
    for &c in cases.iter().filter(|c| **c != 1 && **c != 6) {
        for r in names {
            let metric = Metric::paper(r);
            let no = best_kind(g, c, r, &neural).and_then(|k| stat(g, c, r, &k, metric));
            let gru = stat(g, c, r, "gru", metric);
            if let (Some(no), Some(gru)) = (no, gru) {
                cells.push(metric.better(no.0, gru.0));
            }
        }
    }
    let hits = cells.iter().filter(|x| **x).count();
    lines.push(format!(
        "**Neural operators beat the GRU outside case 1**: {}: the best neural operator is ahead of the GRU \
         by the paper's metric in {hits} of {} case × response cells (cases other than 1 and 6).",
        verdict(hits, cells.len()),
        cells.len()
    ));
    // (4) accuracy rises from case 3 to case 5 (more data), and 8 to 10
    let mut cells = Vec::new();
    for (a, b, c) in [(3u8, 4u8, 5u8), (8, 9, 10)] {
        if ![a, b, c].iter().all(|x| cases.contains(x)) {
            continue;
        }
        for r in names {
            let metric = Metric::paper(r);
            for k in &all {
                let m = |case| stat(g, case, r, k, metric).map(|v| v.0);
                if let (Some(x), Some(y), Some(z)) = (m(a), m(b), m(c)) {
                    cells.push(metric.better(z, y) && metric.better(y, x));
                }
            }
        }
    }
    let hits = cells.iter().filter(|x| **x).count();
    lines.push(format!(
        "**Accuracy rises from case 3 to case 5 (and 8 to 10) as the training data grow**: {}{}.",
        verdict(hits, cells.len()),
        if cells.is_empty() {
            " (needs cases 3, 4 and 5 or 8, 9 and 10: run the full command)".to_string()
        } else {
            format!(
                ": the paper's metric falls case by case for {hits} of {} kind × response pairs",
                cells.len()
            )
        }
    ));
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(case: u8, response: &str, kind: &str, mse: f64, rel_l2: f64) -> TrialRow {
        TrialRow {
            result: TrialResult {
                case,
                response: response.into(),
                mse,
                rel_l2,
                ..Default::default()
            },
            kind: kind.into(),
            ..Default::default()
        }
    }

    fn failed_row(case: u8, response: &str, kind: &str) -> TrialRow {
        let mut r = row(case, response, kind, 0.0, 0.0);
        r.result.error = Some("diverged".into());
        // a failed trial's numbers must not count
        r.result.mse = 1e-9;
        r
    }

    #[test]
    fn a_cell_is_the_mean_and_sample_std_of_its_succeeded_trials() {
        let rows = vec![
            row(2, "heave", "fno", 1.0, 0.1),
            row(2, "heave", "deeponet", 4.0, 0.4),
            row(2, "heave", "fno", 3.0, 0.3),
            failed_row(2, "heave", "fno"),
        ];
        let g = grouped(&rows);
        assert_eq!(kinds(&rows), ["fno", "deeponet"]);
        assert_eq!(g[&(2, "heave".into(), "fno".into())].len(), 3);
        assert_eq!(ok_rows(&g, 2, "heave", "fno").len(), 2);
        assert_eq!(failed(&g, 2, "heave", "fno"), 1);
        assert_eq!(failed(&g, 2, "heave", "deeponet"), 0);
        // (1 + 3) / 2 = 2; sqrt(((1 - 2)^2 + (3 - 2)^2) / 1) = sqrt(2)
        let (m, s) = stat(&g, 2, "heave", "fno", Metric::Mse).unwrap();
        assert!((m - 2.0).abs() < 1e-12 && (s - 2f64.sqrt()).abs() < 1e-12);
        let (m, _) = stat(&g, 2, "heave", "fno", Metric::RelL2).unwrap();
        assert!((m - 0.2).abs() < 1e-12);
        assert!(stat(&g, 3, "heave", "fno", Metric::Mse).is_none());
        assert!(ok_rows(&g, 2, "surge", "fno").is_empty());
    }

    #[test]
    fn the_best_kind_goes_by_mse_and_for_tension_by_relative_l2() {
        let mut rows = Vec::new();
        for r in ["heave", "tension"] {
            rows.push(row(2, r, "fno", 1.0, 0.5));
            rows.push(row(2, r, "gru", 2.0, 0.1));
            rows.push(row(2, r, "wno", 1.0, 0.5));
        }
        rows.push(failed_row(2, "heave", "deeponet"));
        let g = grouped(&rows);
        let among = ["deeponet", "fno", "wno", "gru"];
        assert_eq!(best_kind(&g, 2, "heave", &among).as_deref(), Some("fno"));
        assert_eq!(best_kind(&g, 2, "tension", &among).as_deref(), Some("gru"));
        // a tie goes to the first named
        assert_eq!(
            best_kind(&g, 2, "heave", &["wno", "fno"]).as_deref(),
            Some("wno")
        );
        assert_eq!(best_kind(&g, 2, "heave", &["deeponet"]), None);
        assert_eq!(best_kind(&g, 1, "heave", &among), None);
    }

    #[test]
    fn the_neural_operators_are_every_kind_but_the_gru_and_linear() {
        let kinds = crate::operators::KINDS;
        assert_eq!(&kinds[8..], ["gru", "linear"]);
        assert_eq!(neural_operators(), kinds[..8]);
    }

    #[test]
    fn verdicts_by_the_share_of_cells() {
        assert_eq!(verdict(0, 0), "not tested in this run");
        assert_eq!(verdict(3, 3), "holds");
        assert_eq!(verdict(2, 3), "mostly holds");
        assert_eq!(verdict(1, 2), "holds only in part");
        assert_eq!(verdict(0, 3), "does not hold");
    }

    #[test]
    fn the_reading_checks_each_observation_on_the_cells_run() {
        let rows = vec![
            row(2, "heave", "fno", 1.0, 0.1),
            row(2, "heave", "deeponet", 2.0, 0.2),
            row(2, "heave", "gru", 3.0, 0.3),
            row(2, "surge", "deeponet-history", 5.0, 0.5),
            row(2, "surge", "gru", 4.0, 0.4),
        ];
        let g = grouped(&rows);
        let lines = reading(&g, &[2], &["heave", "surge"]);
        assert_eq!(lines.len(), 4);
        // (1) heave: FNO (1) ahead of DeepONet (2) and GRU (3): 1 of 1 cell
        says(
            &lines[0],
            &["**: holds: FNO is the best"],
            "in 1 of 1 case × response cells.",
        );
        // (2) surge: the GRU (4) beats DeepONet with history (5)
        says(
            &lines[1],
            &["**: does not hold: it is the best of all kinds in 0 of 1 cases"],
            "(best per case: case 2: gru).",
        );
        // (3) heave: FNO 1 < GRU 3 (a hit); surge: DeepONet with history 5 > GRU 4 (a miss)
        says(
            &lines[2],
            &[
                "**: holds only in part: ",
                "in 1 of 2 case × response cells",
            ],
            "",
        );
        // (4) needs cases 3, 4 and 5 (or 8, 9 and 10)
        says(
            &lines[3],
            &[],
            "**: not tested in this run (needs cases 3, 4 and 5 or 8, 9 and 10: run the full command).",
        );
    }

    /// Asserts that `line` holds each of `parts` and ends with `end`.
    fn says(line: &str, parts: &[&str], end: &str) {
        assert!(
            parts.iter().all(|p| line.contains(p)) && line.ends_with(end),
            "{line}"
        );
    }

    #[test]
    fn accuracy_must_fall_case_by_case_to_count() {
        let mut rows = Vec::new();
        // fno falls 3 > 2 > 1; gru does not (1, 2, 3); tension goes by relative L2, which falls
        for (case, fno, gru) in [(3u8, 3.0, 1.0), (4, 2.0, 2.0), (5, 1.0, 3.0)] {
            rows.push(row(case, "heave", "fno", fno, 0.0));
            rows.push(row(case, "heave", "gru", gru, 0.0));
            rows.push(row(case, "tension", "fno", 0.0, fno));
        }
        let g = grouped(&rows);
        let lines = reading(&g, &[3, 4, 5], &["heave", "tension"]);
        says(
            &lines[3],
            &[],
            "**: mostly holds: the paper's metric falls case by case for 2 of 3 kind × response pairs.",
        );
    }
}
