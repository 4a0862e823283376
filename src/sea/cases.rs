//! The paper's ten experiments (Cao et al. 2023, table "Description of the datasets") as data: the
//! sea states of each case, the North Atlantic scatter table with its per-cell counts (cases 3 and 8),
//! the train/validation/test sizes per response and the held-out test sea states. Cases 1-5 use zero
//! initial conditions, 6-10 the same recipes with varying initial conditions.
use super::record::InitialConditions;
use super::SeaError;
use crate::dataset::Response;

/// Tz columns of the scatter table (s).
pub const SCATTER_TZ_S: [f64; 10] = [4.5, 5.5, 6.5, 7.5, 8.5, 9.5, 10.5, 11.5, 12.5, 13.5];

/// Rows (Hs m, counts per Tz column) of the paper's North Atlantic scatter table (1002 samples).
pub const SCATTER_COUNTS: [(f64, [u32; 10]); 12] = [
    (0.5, [3, 14, 21, 13, 4, 1, 0, 0, 0, 0]),
    (1.5, [0, 13, 54, 75, 47, 16, 4, 1, 0, 0]),
    (2.5, [0, 5, 33, 79, 80, 43, 14, 4, 1, 0]),
    (3.5, [0, 1, 14, 46, 65, 48, 21, 6, 2, 0]),
    (4.5, [0, 0, 5, 21, 38, 34, 19, 7, 2, 0]),
    (5.5, [0, 0, 2, 9, 19, 20, 13, 5, 2, 1]),
    (6.5, [0, 0, 1, 3, 8, 11, 8, 4, 2, 1]),
    (7.5, [0, 0, 0, 1, 4, 5, 4, 2, 1, 0]),
    (8.5, [0, 0, 0, 1, 2, 3, 3, 2, 1, 0]),
    (9.5, [0, 0, 0, 0, 1, 1, 2, 1, 1, 0]),
    (10.5, [0, 0, 0, 0, 0, 1, 1, 1, 0, 0]),
    (11.5, [0, 0, 0, 0, 0, 0, 1, 0, 0, 0]),
];

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SeaStateCount {
    pub hs: f64,
    pub tz: f64,
    pub count: usize,
}

/// The 73 non-empty cells of the scatter table with their counts.
pub fn north_atlantic_scatter() -> Vec<SeaStateCount> {
    SCATTER_COUNTS
        .iter()
        .flat_map(|(hs, row)| {
            row.iter()
                .zip(SCATTER_TZ_S)
                .filter(|(c, _)| **c > 0)
                .map(|(c, tz)| SeaStateCount {
                    hs: *hs,
                    tz,
                    count: *c as usize,
                })
        })
        .collect()
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct CaseSplitSizes {
    pub train: usize,
    pub validation: usize,
    pub test: usize,
}

/// A case: training sea states with their counts, and the held-out sea states whose records
/// are validation first, then test.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CaseRecipe {
    pub case: u8,
    pub response: Response,
    pub initial: InitialConditions,
    pub train: Vec<SeaStateCount>,
    /// Held-out sea state(s): `count` is validation + test records of that sea state.
    pub held_out: Vec<SeaStateCount>,
    pub sizes: CaseSplitSizes,
    pub scale: f64,
}

fn scaled(n: usize, scale: f64) -> usize {
    if n == 0 {
        0
    } else {
        ((n as f64 * scale).round() as usize).max(1)
    }
}

/// The recipe of case 1..=10 for one response; `scale` in (0, 1] shrinks every count
/// (rounded, at least 1 per non-empty cell) for quick runs.
pub fn case_recipe(case: u8, response: Response, scale: f64) -> Result<CaseRecipe, SeaError> {
    case_recipe_with(case, response, scale, 0)
}

/// As `case_recipe`, with at least `min_eval` validation and `min_eval` test records (capped by the
/// full case's counts) whatever the scale.
pub fn case_recipe_with(
    case: u8,
    response: Response,
    scale: f64,
    min_eval: usize,
) -> Result<CaseRecipe, SeaError> {
    if !(scale > 0.0 && scale <= 1.0) {
        return Err(SeaError::invalid(
            "scale",
            format!("expected 0 < scale <= 1, got {scale}"),
        ));
    }
    let (base, initial) = match case {
        1..=5 => (case, InitialConditions::Zero),
        6..=10 => (case - 5, InitialConditions::Varying),
        _ => {
            return Err(SeaError::invalid(
                "case",
                format!("expected a case number 1..10, got {case}"),
            ))
        }
    };
    let sizes = |train, validation, test| CaseSplitSizes {
        train,
        validation,
        test,
    };
    let (train, held, full) = match base {
        1 => {
            let s = match response {
                Response::Heave | Response::Pitch => sizes(800, 100, 100),
                Response::Tension => sizes(2800, 100, 100),
                Response::Surge => sizes(7200, 400, 400),
            };
            let one = |count| {
                vec![SeaStateCount {
                    hs: 5.5,
                    tz: 13.5,
                    count,
                }]
            };
            (one(s.train), one(s.validation + s.test), s)
        }
        2 => {
            let mut train = Vec::new();
            for hs in [3.5, 4.5] {
                for tz in [7.5, 8.5, 9.5, 10.5] {
                    if !(hs == 3.5 && tz == 8.5) {
                        train.push(SeaStateCount {
                            hs,
                            tz,
                            count: 2000,
                        });
                    }
                }
            }
            (
                train,
                vec![SeaStateCount {
                    hs: 3.5,
                    tz: 8.5,
                    count: 2000,
                }],
                sizes(14000, 1000, 1000),
            )
        }
        _ => {
            let cells = north_atlantic_scatter();
            let is_held = |c: &SeaStateCount| c.hs == 2.5 && c.tz == 9.5;
            let (per_cell, s) = match base {
                3 => (None, sizes(959, 23, 20)),
                4 => (Some(200), sizes(14400, 100, 100)),
                _ => (Some(300), sizes(21600, 100, 200)),
            };
            let train = cells
                .iter()
                .filter(|c| !is_held(c))
                .map(|c| SeaStateCount {
                    count: per_cell.unwrap_or(c.count),
                    ..*c
                })
                .collect();
            (
                train,
                vec![SeaStateCount {
                    hs: 2.5,
                    tz: 9.5,
                    count: s.validation + s.test,
                }],
                s,
            )
        }
    };
    let train: Vec<SeaStateCount> = train
        .into_iter()
        .map(|c: SeaStateCount| SeaStateCount {
            count: scaled(c.count, scale),
            ..c
        })
        .collect();
    let validation = scaled(full.validation, scale).max(min_eval.min(full.validation));
    let test = scaled(full.test, scale).max(min_eval.min(full.test));
    let held_out = held
        .into_iter()
        .map(|c| SeaStateCount {
            count: validation + test,
            ..c
        })
        .collect();
    Ok(CaseRecipe {
        case,
        response,
        initial,
        sizes: CaseSplitSizes {
            train: train.iter().map(|c| c.count).sum(),
            validation,
            test,
        },
        train,
        held_out,
        scale,
    })
}
