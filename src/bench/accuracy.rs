//! The accuracy bench's rows and what its report computes from them: the mean and spread of each
//! (case, response, model) cell, the issue's targets, and the readings of each table.

use std::fmt::Write as _;

use super::{median, Measured, Metric, TrialResult};
use crate::operators::Predictability;

/// One response of one training.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Row {
    /// `train_s` is the wall seconds of the training (one multi-response training: the same for each
    /// response).
    #[serde(flatten)]
    pub result: TrialResult,
    /// The kind; "fno (multi)" for one network predicting every response, "neuraloperator fno" for the peer.
    pub model: String,
    /// CPU seconds of the training.
    pub cpu_s: f64,
    /// Seconds of the budget's clock at the end of the first epoch whose validation relative L2 was at
    /// most 0.1 / 0.05 (empty: never within the budget).
    pub reach_0_1_s: Option<f64>,
    pub reach_0_05_s: Option<f64>,
}

/// Validation relative L2 levels whose time to reach is reported.
pub const LEVELS: [f64; 2] = [0.1, 0.05];

/// The kinds of the accuracy issue (`seakeep bench accuracy`'s default): the floor and one of each family.
pub const ISSUE_KINDS: [&str; 7] = [
    "linear",
    "fno",
    "pod-deeponet",
    "deeponet-history",
    "w-deeponet",
    "sa-wno",
    "gru",
];

impl Row {
    /// Seconds to reach `LEVELS[i]` (none: never within the budget).
    pub fn reach_s(&self, i: usize) -> Option<f64> {
        [self.reach_0_1_s, self.reach_0_05_s][i]
    }
}

impl Measured for Row {
    fn value(&self, metric: Metric) -> f64 {
        match metric {
            Metric::CpuS => self.cpu_s,
            _ => self.result.value(metric).unwrap_or(f64::NAN),
        }
    }
    fn failed(&self) -> bool {
        self.result.error.is_some()
    }
}

/// (case, response, model): the key of a summary cell.
pub type CellKey = (u8, String, String);

/// Mean and spread over trials of one (case, response, model) cell.
#[derive(Debug, Clone, Default)]
pub struct Cell {
    pub case: u8,
    pub response: String,
    pub model: String,
    pub trials: usize,
    pub failed: usize,
    pub rel_l2: Option<(f64, f64)>,
    pub skill: Option<(f64, f64)>,
    pub fluct_rel_l2: Option<(f64, f64)>,
    /// Median over trials that reached it, and how many did.
    pub reach: [(Option<f64>, usize); 2],
    pub epochs: f64,
    pub cpu_s: f64,
    pub params: i64,
    pub predict_1000_s: Option<f64>,
    pub error: Option<String>,
}

impl Cell {
    /// Mean and sample standard deviation of `metric` over the succeeded trials (none for a metric the
    /// cell does not keep).
    pub fn stat(&self, metric: Metric) -> Option<(f64, f64)> {
        match metric {
            Metric::RelL2 => self.rel_l2,
            Metric::Skill => self.skill,
            Metric::FluctRelL2 => self.fluct_rel_l2,
            _ => None,
        }
    }
}

/// The cells of `rows`, in first-seen order of (case, response, model).
pub fn summarise(rows: &[Row]) -> Vec<Cell> {
    let mut groups: Vec<(CellKey, Vec<&Row>)> = Vec::new();
    for r in rows {
        let key = (r.result.case, r.result.response.clone(), r.model.clone());
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push(r),
            None => groups.push((key, vec![r])),
        }
    }
    groups
        .into_iter()
        .map(|((case, response, model), rs)| {
            let ok: Vec<&Row> = rs.iter().copied().filter(|r| !r.failed()).collect();
            let reach = |i: usize| {
                let hit: Vec<f64> = ok.iter().filter_map(|r| r.reach_s(i)).collect();
                let n = hit.len();
                ((n > 0).then(|| median(hit)), n)
            };
            Cell {
                case,
                response,
                model,
                trials: rs.len(),
                failed: rs.len() - ok.len(),
                rel_l2: super::stat(&ok, Metric::RelL2),
                skill: super::stat(&ok, Metric::Skill),
                fluct_rel_l2: super::stat(&ok, Metric::FluctRelL2),
                reach: [reach(0), reach(1)],
                epochs: super::mean(&ok, Metric::Epochs),
                cpu_s: super::mean(&ok, Metric::CpuS),
                params: ok.first().map_or(0, |r| r.result.params),
                predict_1000_s: rs.iter().find_map(|r| r.result.predict_1000_s),
                error: rs.iter().find_map(|r| r.result.error.clone()),
            }
        })
        .collect()
}

/// The targets of the accuracy issue on case 2 (zero initial conditions): relative L2 of heave,
/// pitch and surge, the fluctuation relative L2 of tension.
pub fn target(response: &str) -> Option<(f64, &'static str)> {
    match response {
        "heave" | "pitch" => Some((0.05, "relative L2")),
        "tension" => Some((0.15, "fluctuation relative L2")),
        "surge" => Some((0.25, "relative L2")),
        _ => None,
    }
}

/// The metric a response's target and reading go by: relative L2, for tension that of its fluctuation
/// (the pretension alone keeps tension's plain relative L2 small).
pub fn target_metric(response: &str) -> Metric {
    if response == "tension" {
        Metric::FluctRelL2
    } else {
        Metric::RelL2
    }
}

/// The mean of a cell's target metric.
pub fn target_value(c: &Cell) -> Option<f64> {
    c.stat(target_metric(&c.response)).map(|m| m.0)
}

/// What one case and response's table says: the best neural kind against the floor, the ceiling and
/// (case 2) the issue's target.
pub fn reading(
    case: u8,
    response: &str,
    pred: Option<&Predictability>,
    best_possible: Option<f64>,
    cells: &[&Cell],
) -> String {
    let mut s = String::new();
    let score = |c: &&&Cell| target_value(c).unwrap_or(f64::INFINITY);
    let linear = cells.iter().find(|c| c.model == "linear");
    let best = cells
        .iter()
        .filter(|c| c.model != "linear" && !c.model.starts_with("neuraloperator"))
        .min_by(|a, b| score(a).total_cmp(&score(b)));
    let what = if response == "tension" {
        "fluctuation relative L2"
    } else {
        "relative L2"
    };
    if let (Some(b), Some(l)) = (best, linear) {
        let (bv, lv) = (target_value(b), target_value(l));
        if let (Some(bv), Some(lv)) = (bv, lv) {
            let verdict = if bv < lv {
                format!(
                    "beats `linear` ({lv:.4}) by {:.0} %",
                    100.0 * (1.0 - bv / lv)
                )
            } else {
                format!("does not beat `linear` ({lv:.4})")
            };
            let room = pred.map(|p| 1.0 - p.explained_variance);
            let why = match room {
                Some(room) if bv >= lv && room < 0.02 => format!(
                    " A linear filter already explains {:.1} % of the held-out variance: the {:.1} % left is \
                     little room for a nonlinear model to show, and the budget is spent learning what the \
                     filter gets in closed form.",
                    100.0 * (1.0 - room),
                    100.0 * room
                ),
                Some(room) if bv >= lv => format!(
                    " The linear filter leaves {:.1} % of the held-out variance unexplained, room this budget \
                     did not let any neural kind use.",
                    100.0 * room
                ),
                _ => String::new(),
            };
            let _ = write!(
                s,
                "Best neural kind by {what}: **{}** at {bv:.4}, which {verdict}.{why}",
                b.model
            );
            if let Some(c) = best_possible.filter(|c| c.is_finite() && lv > *c) {
                let _ = if bv < lv {
                    write!(
                        s,
                        " The best possible given the record is {c:.4}: the best neural kind has \
                         closed {:.0} % of the gap from `linear` to it.",
                        100.0 * ((lv - bv) / (lv - c)).min(1.0)
                    )
                } else {
                    write!(
                        s,
                        " The best possible given the record is {c:.4}: the whole gap from `linear` \
                         to it is still open."
                    )
                };
            }
        }
    }
    if case == 2 {
        if let (Some((goal, name)), Some(b)) = (target(response), best) {
            let v = target_value(b).unwrap_or(f64::NAN);
            // A run of some kinds only cannot say that none of the others would meet it.
            let absent: Vec<&str> = ISSUE_KINDS
                .into_iter()
                .filter(|k| !cells.iter().any(|c| c.model == *k))
                .collect();
            let _ = write!(
                s,
                " Target for case 2: {name} <= {goal}: {}.",
                if v <= goal {
                    format!("met ({v:.4})")
                } else if absent.is_empty() {
                    format!("not met ({v:.4})")
                } else {
                    format!(
                        "not met by the kinds of this run ({v:.4}; not in it: {})",
                        absent.join(", ")
                    )
                }
            );
        }
    }
    s.push_str("\n\n");
    s
}

/// Multi-response networks beside one network per response: accuracy per response, and cost (one
/// budget for all responses against one budget each).
pub fn multi_reading(cells: &[Cell]) -> String {
    let multi: Vec<&Cell> = cells
        .iter()
        .filter(|c| c.model.ends_with(" (multi)"))
        .collect();
    if multi.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "## Multi-response networks\n\nOne network predicting every response (one output channel each, \
         each response normalised on its own) trains under one budget; one network per response needs \
         one budget per response, so the multi-response form costs 1/R of the training time for R \
         responses, and one prediction pass instead of R.\n\n\
         | case | response | kind | one network per response: rel. L2 / skill | multi-response: rel. L2 / skill |\n|---|---|---|---|---|\n",
    );
    for m in multi {
        let kind = m.model.trim_end_matches(" (multi)");
        let single = cells
            .iter()
            .find(|c| c.case == m.case && c.response == m.response && c.model == kind);
        let f = |c: Option<&Cell>| match c.and_then(|c| Some((c.rel_l2?, c.skill?))) {
            Some((r, k)) => format!("{:.4} / {:.4}", r.0, k.0),
            None => "-".into(),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {kind} | {} | {} |",
            m.case,
            m.response,
            f(single),
            f(Some(m))
        );
    }
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::Response;

    fn row(model: &str, rel_l2: f64, skill: f64, fluct_rel_l2: f64) -> Row {
        Row {
            result: TrialResult {
                case: 2,
                response: "heave".into(),
                rel_l2,
                skill,
                fluct_rel_l2,
                ..Default::default()
            },
            model: model.into(),
            ..Default::default()
        }
    }

    /// `row` with changes to its shared part.
    fn with(mut r: Row, change: impl FnOnce(&mut TrialResult)) -> Row {
        change(&mut r.result);
        r
    }

    fn predictability(explained_variance: f64) -> Predictability {
        Predictability {
            response: Response::Heave,
            explained_variance,
            linear_skill: 0.0,
            linear_mse: 0.0,
            linear_rel_l2: 0.0,
            trivial_mse: 0.0,
            trivial_rel_l2: 0.0,
            records_used: 0,
            records_total: 0,
            fit_records: 0,
            ridge_records: 0,
            heldout_records: 0,
            heldout: String::new(),
            ridge: 0.0,
            noncausal_taps: 0,
            causal_taps: 0,
            with_ic: false,
            seconds: 0.0,
        }
    }

    #[test]
    fn summarise_keeps_first_seen_order_and_leaves_failed_trials_out() {
        let rows = vec![
            Row {
                cpu_s: 100.0,
                reach_0_1_s: Some(10.0),
                ..with(row("fno", 0.1, 0.9, 0.2), |r| {
                    (r.trial, r.epochs, r.params) = (0, 4, 7);
                    r.predict_1000_s = Some(0.5);
                })
            },
            row("linear", 0.2, 0.8, 0.3),
            Row {
                cpu_s: 200.0,
                reach_0_1_s: Some(30.0),
                ..with(row("fno", 0.3, 0.7, 0.4), |r| {
                    (r.trial, r.epochs, r.params) = (1, 6, 7);
                })
            },
            Row {
                reach_0_1_s: Some(1.0),
                ..with(row("fno", 9.0, -9.0, 9.0), |r| {
                    r.trial = 2;
                    r.error = Some("out of memory".into());
                })
            },
        ];
        let cells = summarise(&rows);
        assert_eq!(cells.len(), 2);
        let (fno, linear) = (&cells[0], &cells[1]);
        assert_eq!(
            (fno.model.as_str(), linear.model.as_str()),
            ("fno", "linear")
        );
        assert_eq!((fno.trials, fno.failed), (3, 1));
        // trials 0 and 1: mean 0.2, sample std sqrt(0.02) of the relative L2; 0.8 of the skill
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        let (m, s) = fno.rel_l2.unwrap();
        assert!(close(m, 0.2) && close(s, 0.02f64.sqrt()), "{m} {s}");
        assert!(close(fno.skill.unwrap().0, 0.8));
        assert!(close(fno.fluct_rel_l2.unwrap().0, 0.3));
        // the median of 10 and 30 (the failed trial's 1 s does not count); nobody reached 0.05
        assert_eq!(fno.reach, [(Some(20.0), 2), (None, 0)]);
        assert!(close(fno.epochs, 5.0) && close(fno.cpu_s, 150.0));
        assert_eq!(fno.params, 7);
        assert_eq!(fno.predict_1000_s, Some(0.5));
        assert_eq!(fno.error.as_deref(), Some("out of memory"));
        assert_eq!(
            (linear.trials, linear.failed, linear.error.clone()),
            (1, 0, None)
        );
        assert_eq!(linear.rel_l2.map(|m| m.0), Some(0.2));
    }

    #[test]
    fn tension_is_judged_by_its_fluctuation() {
        assert_eq!(target_metric("tension"), Metric::FluctRelL2);
        assert_eq!(target_metric("surge"), Metric::RelL2);
        let tension = |r: &mut TrialResult| r.response = "tension".into();
        let cells = summarise(&[with(row("fno", 0.01, 0.5, 0.4), tension)]);
        assert_eq!(target_value(&cells[0]), Some(0.4));
        assert_eq!(target("tension"), Some((0.15, "fluctuation relative L2")));
        assert_eq!(target("heave"), Some((0.05, "relative L2")));
        assert_eq!(target("yaw"), None);
    }

    #[test]
    fn the_reading_sets_the_best_neural_kind_against_linear_the_ceiling_and_the_target() {
        let cells = summarise(&[
            row("linear", 0.2, 0.8, 0.3),
            row("fno", 0.1, 0.9, 0.2),
            row("gru", 0.15, 0.85, 0.2),
            // the peer is not one of ours: never the best neural kind
            row("neuraloperator fno", 0.01, 0.99, 0.01),
        ]);
        let here: Vec<&Cell> = cells.iter().collect();
        let text = reading(2, "heave", Some(&predictability(0.9)), Some(0.05), &here);
        // gap closed: (0.2 - 0.1) / (0.2 - 0.05) = 67 %
        assert_eq!(
            text,
            "Best neural kind by relative L2: **fno** at 0.1000, which beats `linear` (0.2000) by 50 %. \
             The best possible given the record is 0.0500: the best neural kind has closed 67 % of the \
             gap from `linear` to it. Target for case 2: relative L2 <= 0.05: not met by the kinds of \
             this run (0.1000; not in it: pod-deeponet, deeponet-history, w-deeponet, sa-wno).\n\n"
        );
        // no target outside case 2
        let text = reading(7, "heave", None, None, &here);
        assert!(!text.contains("Target"), "{text}");
    }

    #[test]
    fn a_kind_behind_linear_is_told_how_much_room_the_filter_left() {
        let tension = |r: &mut TrialResult| r.response = "tension".into();
        let cells = summarise(&[
            with(row("linear", 0.01, 0.8, 0.4), tension),
            with(row("fno", 0.001, 0.9, 0.5), tension),
        ]);
        let here: Vec<&Cell> = cells.iter().collect();
        let text = reading(2, "tension", Some(&predictability(0.99)), Some(0.1), &here);
        assert!(
            text.starts_with(
                "Best neural kind by fluctuation relative L2: **fno** at 0.5000, which does not beat \
                 `linear` (0.4000). A linear filter already explains 99.0 % of the held-out variance"
            ),
            "{text}"
        );
        assert!(
            text.contains("the whole gap from `linear` to it is still open."),
            "{text}"
        );
        assert!(
            text.ends_with(
                "Target for case 2: fluctuation relative L2 <= 0.15: not met by the kinds of this run \
                 (0.5000; not in it: pod-deeponet, deeponet-history, w-deeponet, sa-wno, gru).\n\n"
            ),
            "{text}"
        );
    }

    #[test]
    fn multi_response_networks_sit_beside_one_network_per_response() {
        assert_eq!(multi_reading(&summarise(&[row("fno", 0.1, 0.9, 0.2)])), "");
        let cells = summarise(&[
            row("fno", 0.1, 0.9, 0.2),
            row("fno (multi)", 0.2, 0.8, 0.3),
            row("gru (multi)", 0.3, 0.7, 0.3),
        ]);
        let text = multi_reading(&cells);
        assert!(text.starts_with("## Multi-response networks\n"), "{text}");
        assert!(
            text.ends_with(
                "| 2 | heave | fno | 0.1000 / 0.9000 | 0.2000 / 0.8000 |\n\
                 | 2 | heave | gru | - | 0.3000 / 0.7000 |\n\n"
            ),
            "{text}"
        );
    }
}
