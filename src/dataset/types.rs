//! Shared contract between the `sea`, `dataset` and `operators` modules of seakeep.
//! This file becomes `src/dataset/types.rs` in the main crate, re-exported as `crate::dataset::{Dataset, Response}`.
//! Do not change field names or meanings without telling the integrator.
use std::collections::BTreeMap;

/// The four responses a model can be trained for (DESIGN.md). Units: surge/heave m, pitch deg, tension kN.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Response {
    Surge,
    Heave,
    Pitch,
    Tension,
}

impl Response {
    pub const ALL: [Response; 4] = [
        Response::Surge,
        Response::Heave,
        Response::Pitch,
        Response::Tension,
    ];
    /// The NPZ array name, also the CLI/HTTP spelling.
    pub fn name(self) -> &'static str {
        match self {
            Response::Surge => "surge",
            Response::Heave => "heave",
            Response::Pitch => "pitch",
            Response::Tension => "tension",
        }
    }
    pub fn unit(self) -> &'static str {
        match self {
            Response::Surge | Response::Heave => "m",
            Response::Pitch => "deg",
            Response::Tension => "kN",
        }
    }
    pub fn parse(s: &str) -> Option<Response> {
        Response::ALL.into_iter().find(|r| r.name() == s)
    }
}

/// Split codes of the optional `split` array.
pub const SPLIT_TRAIN: u8 = 0;
pub const SPLIT_VALIDATION: u8 = 1;
pub const SPLIT_TEST: u8 = 2;

/// A dataset in memory: the arrays of DESIGN.md, row-major, records of `nt` points each.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// [nt] s, uniform grid starting at 0 (default nt = 1000, dt = 0.2).
    pub t: Vec<f64>,
    /// [n, nt] m, wave elevation at the platform's reference point.
    pub eta: Vec<f32>,
    /// [n, nt] per response present (a dataset may hold any non-empty subset).
    pub responses: BTreeMap<Response, Vec<f32>>,
    /// [n, 6] surge, heave, pitch (m, m, deg) then their rates (m/s, m/s, deg/s) at t = 0; zeros for zero-IC data.
    pub ic: Vec<f32>,
    /// [n] m, significant wave height of each record's sea state.
    pub hs: Vec<f64>,
    /// [n] s, zero-crossing period of each record's sea state.
    pub tz: Vec<f64>,
    /// [n] the RNG seed of each record.
    pub seed: Vec<i64>,
    /// [n] optional split per record: 0 train, 1 validation, 2 test.
    pub split: Option<Vec<u8>>,
}

impl Dataset {
    pub fn len(&self) -> usize {
        self.hs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.hs.is_empty()
    }
    pub fn nt(&self) -> usize {
        self.t.len()
    }
    /// Record `i` of an [n, nt] array.
    pub fn row<'a>(&self, array: &'a [f32], i: usize) -> &'a [f32] {
        let nt = self.nt();
        &array[i * nt..(i + 1) * nt]
    }
}
