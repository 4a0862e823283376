//! Model specs shared by the operator tests.

use seakeep::dataset::Response;
use seakeep::operators::{preset, ModelSpec};

/// The small FNO preset for heave at 120 points with 10 % domain padding and 6 modes: the padded case
/// (on the DFT path) of the fast-path and inference-form checks.
pub fn padded_small_fno() -> ModelSpec {
    let mut spec = preset("fno", "small", Response::Heave, 120, false)
        .unwrap()
        .spec;
    if let ModelSpec::Fno(f) = &mut spec {
        f.padding_fraction = 0.1;
        f.modes = 6;
    }
    spec
}
