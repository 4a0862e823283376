//! MATLAB `.mat` level 5 (v5/v6/v7: `save -v7`, `scipy.io.savemat`): numeric matrices of any
//! class stored as any numeric element type, plain or inside `miCOMPRESSED` (zlib) elements, in
//! either byte order. Cells, structs, chars, sparse and complex matrices are skipped or refused by
//! name; v7.3 (HDF5) files are refused with advice to re-save as `-v7` or convert to NPZ.
//!
//! Two layouts map to a [`Dataset`]:
//! * seakeep names (`t`, `eta`, `heave`, ...) as in DESIGN.md; MATLAB vectors [1, k] or [k, 1] of
//!   `t`, `hs`, `tz`, `seed`, `split` count as [k].
//! * the paper's (Cao et al. 2023) `data.mat`: `f_train`/`u_train`, `f_vali`/`u_vali`,
//!   `f_test`/`u_test` [n_s, nt] (row = sample) and `x_train`/`x_vali`/`x_test` time grids
//!   ([nt, k]: column 0 is used, as the paper's code does; or [k, nt]: row 0). The file holds one
//!   response, which the caller names. Rows are stacked train, validation, test with split codes
//!   0, 1, 2; the grid is shifted to start at 0 (`t = x − x[0]`); without any `x_*` the paper's
//!   dt = 0.2 s is assumed. `ic`, `hs`, `tz`, `seed` get their defaults.

mod paper;
mod read;
mod write;

use super::arrays::Arrays;
use super::arrays::{dataset_from_arrays, found_list};
use super::error::{DatasetError, Result};
use super::{Dataset, Limits, Response, SPLIT_TEST, SPLIT_TRAIN, SPLIT_VALIDATION};
pub use paper::{dataset_to_paper_mat, paper_to_dataset};
pub use read::read_mat_arrays;
pub use write::{dataset_to_mat, write_mat};

const FMT: &str = "mat";
/// The paper's sampling step, assumed when a paper-layout file has no `x_*` grid.
pub const PAPER_DT: f64 = 0.2;
/// The paper layout's split suffixes and the split code each maps to.
pub const PAPER_SPLITS: [(&str, u8); 3] = [
    ("train", SPLIT_TRAIN),
    ("vali", SPLIT_VALIDATION),
    ("test", SPLIT_TEST),
];

const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_INT16: u32 = 3;
const MI_UINT16: u32 = 4;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_SINGLE: u32 = 7;
const MI_DOUBLE: u32 = 9;
const MI_INT64: u32 = 12;
const MI_UINT64: u32 = 13;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;

const MX_DOUBLE: u32 = 6;
const MX_SINGLE: u32 = 7;
const MX_INT8: u32 = 8;
const MX_UINT8: u32 = 9;
const MX_INT32: u32 = 12;
const MX_INT64: u32 = 14;
const MX_UINT64: u32 = 15;
const FLAG_COMPLEX: u32 = 0x0800;
const FLAG_LOGICAL: u32 = 0x0200;
/// Treats MATLAB's [1, k] / [k, 1] matrices of the 1-D seakeep arrays as [k].
pub fn squeeze_vectors(mut a: Arrays) -> Arrays {
    for name in ["t", "hs", "tz", "seed", "split"] {
        if let Some(arr) = a.get_mut(name) {
            if let [1, k] | [k, 1] = arr.shape.as_slice() {
                arr.shape = vec![*k];
            }
        }
    }
    a
}

/// Reads a .mat dataset in either layout (module doc). `response` names what the paper layout's
/// `u_*` arrays hold; it is ignored for the seakeep layout.
pub fn read_mat(bytes: &[u8], response: Option<Response>, limits: &Limits) -> Result<Dataset> {
    let arrays = read_mat_arrays(bytes, limits)?;
    if arrays.contains_key("eta") {
        return dataset_from_arrays(squeeze_vectors(arrays));
    }
    if PAPER_SPLITS
        .iter()
        .any(|(s, _)| arrays.contains_key(&format!("f_{s}")))
    {
        let response = response.ok_or_else(|| {
            DatasetError::Invalid(
                "this .mat file has the paper's layout (f_*/u_*/x_*): say which response u_* \
                 holds (surge, heave, pitch or tension)"
                    .into(),
            )
        })?;
        return paper_to_dataset(arrays, response);
    }
    Err(DatasetError::MissingArray {
        name: "eta (seakeep layout) or f_train (paper layout)".into(),
        found: found_list(&arrays),
    })
}
