//! The CSV layout of a dataset: "long" form, one line per (record, time step), as a spreadsheet or
//! `pandas.DataFrame.to_csv(index=False)` produces it:
//!
//! ```text
//! record,t,eta,heave,hs,tz,seed,split
//! 0,0.0,0.12,0.010,5.5,13.5,7,0
//! 0,0.2,0.31,0.013,5.5,13.5,7,0
//! 1,0.0,-0.05,0.002,5.5,13.5,8,2
//! 1,0.2,0.02,0.004,5.5,13.5,8,2
//! ```
//!
//! * A header line is required; names are case-insensitive and in any order. Delimiter `,`
//!   (or `;` / tab when the header has no comma). A UTF-8 BOM, blank lines and lines starting
//!   with `#` are skipped; fields may be wrapped in double quotes but must not contain the
//!   delimiter. Columns with an empty name or named `index` / `Unnamed: …` (pandas' index) are
//!   ignored; any other unknown column is an error (catches typos).
//! * Per time step: `t` (or `time`, s), `eta` (m), and at least one of `surge`, `heave` (m),
//!   `pitch` (deg), `tension` (kN).
//! * `record` (integer id) groups lines into records, ordered by ascending id; ids need not be
//!   contiguous. Without a `record` column the whole file is one record. Within a record lines
//!   are in time order, and every record has the same `t` grid (uniform from 0, see `validate`).
//! * Per record, repeated on each of its lines (or left blank after the first): `hs`, `tz`,
//!   `seed`, `split` and the initial conditions `ic_surge`, `ic_heave`, `ic_pitch`,
//!   `ic_surge_rate`, `ic_heave_rate`, `ic_pitch_rate`. Absent columns or blank cells take the
//!   defaults (ic 0, hs/tz 0 = unknown, seed −1); a present `split` column needs a value for
//!   every record. Conflicting values within one record are an error.
//! * Errors name the line (1-based) and column.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::arrays::{dataset_from_arrays, Arrays};
use super::error::{malformed, DatasetError, Result};
use super::npy::{ArrayData, NdArray};
use super::validate::{validate, TIME_GRID_RTOL};
use super::{Dataset, Response};

const FMT: &str = "csv";
/// Per-record columns, in the order written; ic_* map to `ic` columns 0..6.
const META: [&str; 10] = [
    "hs",
    "tz",
    "seed",
    "split",
    "ic_surge",
    "ic_heave",
    "ic_pitch",
    "ic_surge_rate",
    "ic_heave_rate",
    "ic_pitch_rate",
];

#[derive(Default)]
struct Record {
    first_line: usize,
    t: Vec<f64>,
    eta: Vec<f32>,
    resp: Vec<Vec<f32>>,
    meta: [Option<f64>; 10],
}

fn unquote(s: &str) -> &str {
    let s = s.trim();
    s.strip_prefix('"')
        .and_then(|x| x.strip_suffix('"'))
        .unwrap_or(s)
        .trim()
}

fn err_at(line: usize, col: &str, msg: String) -> DatasetError {
    malformed(FMT, format!("line {line}, column `{col}`: {msg}"))
}

/// A finite number of column `col`, parsed straight to its type (f32 at one correct rounding, so
/// written floats read back bit-exactly).
fn num<T: std::str::FromStr + Copy + Into<f64>>(line: usize, col: &str, s: &str) -> Result<T> {
    let v: T = s
        .parse()
        .map_err(|_| err_at(line, col, format!("cannot read {s:?} as a number")))?;
    if !v.into().is_finite() {
        return Err(DatasetError::NonFinite {
            array: col.into(),
            position: format!("line {line}"),
            value: s.into(),
        });
    }
    Ok(v)
}

/// Reads the CSV layout (module doc) into a validated dataset.
pub fn read_csv(bytes: &[u8]) -> Result<Dataset> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let text = std::str::from_utf8(bytes)
        .map_err(|e| malformed(FMT, format!("not UTF-8 text (byte {})", e.valid_up_to())))?;
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')))
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let (_, header) = lines
        .next()
        .ok_or_else(|| malformed(FMT, "no header line (the input has no data)"))?;
    let delim = if header.contains(',') {
        ','
    } else if header.contains(';') {
        ';'
    } else if header.contains('\t') {
        '\t'
    } else {
        ','
    };
    let names: Vec<String> = header
        .split(delim)
        .map(|s| unquote(s).to_ascii_lowercase())
        .collect();
    let find = |n: &str| names.iter().position(|c| c == n);
    let mut used = vec![false; names.len()];
    let mut col = |n: &str| {
        let p = find(n);
        if let Some(i) = p {
            used[i] = true;
        }
        p
    };
    let c_record = col("record");
    let c_t = col("t")
        .or_else(|| col("time"))
        .ok_or_else(|| DatasetError::MissingArray {
            name: "t (column `t` or `time`)".into(),
            found: names.join(", "),
        })?;
    let c_eta = col("eta").ok_or_else(|| DatasetError::MissingArray {
        name: "eta".into(),
        found: names.join(", "),
    })?;
    let c_resp: Vec<(Response, usize)> = Response::ALL
        .into_iter()
        .filter_map(|r| col(r.name()).map(|c| (r, c)))
        .collect();
    let c_meta: Vec<Option<usize>> = META.iter().map(|m| col(m)).collect();
    for (i, n) in names.iter().enumerate() {
        let ignorable = n.is_empty() || n == "index" || n.starts_with("unnamed:");
        if !used[i] && !ignorable {
            return Err(malformed(
                FMT,
                format!(
                    "unknown column `{n}`; known: record, t, eta, surge, heave, pitch, tension, {}",
                    META.join(", ")
                ),
            ));
        }
    }

    if c_resp.is_empty() {
        return Err(DatasetError::Invalid(format!(
            "no response column: expected at least one of surge, heave, pitch, tension (columns: {})",
            names.join(", ")
        )));
    }

    let mut records: BTreeMap<i64, Record> = BTreeMap::new();
    for (ln, line) in lines {
        let fields: Vec<&str> = line.split(delim).map(unquote).collect();
        if fields.len() != names.len() {
            return Err(malformed(
                FMT,
                format!(
                    "line {ln} has {} fields, the header has {}",
                    fields.len(),
                    names.len()
                ),
            ));
        }
        let id = match c_record {
            None => 0,
            Some(c) => {
                let v = num::<f64>(ln, "record", fields[c])?;
                if v.fract() != 0.0 || v.abs() > 9e15 {
                    return Err(err_at(ln, "record", format!("{v} is not an integer id")));
                }
                v as i64
            }
        };
        let rec = records.entry(id).or_insert_with(|| Record {
            first_line: ln,
            resp: vec![Vec::new(); c_resp.len()],
            ..Record::default()
        });
        rec.t.push(num(ln, "t", fields[c_t])?);
        rec.eta.push(num::<f32>(ln, "eta", fields[c_eta])?);
        for (k, (r, c)) in c_resp.iter().enumerate() {
            rec.resp[k].push(num::<f32>(ln, r.name(), fields[*c])?);
        }
        for (k, c) in c_meta.iter().enumerate() {
            let Some(c) = c else { continue };
            if fields[*c].is_empty() {
                continue;
            }
            let v = num(ln, META[k], fields[*c])?;
            match rec.meta[k] {
                None => rec.meta[k] = Some(v),
                Some(old) if old == v => {}
                Some(old) => {
                    return Err(err_at(
                        ln,
                        META[k],
                        format!(
                        "{v} differs from {old} given earlier for record {id} (a per-record value)"
                    ),
                    ))
                }
            }
        }
    }
    assemble(records, &c_resp, &c_meta)
}

fn assemble(
    records: BTreeMap<i64, Record>,
    c_resp: &[(Response, usize)],
    c_meta: &[Option<usize>],
) -> Result<Dataset> {
    let Some((&id0, first)) = records.iter().next() else {
        return Err(DatasetError::Invalid(
            "the CSV has a header but no data lines (N = 0)".into(),
        ));
    };
    let t = first.t.clone();
    let nt = t.len();
    let dt = if nt > 1 {
        (t[nt - 1] - t[0]) / (nt - 1) as f64
    } else {
        1.0
    };
    let n = records.len();
    let mut eta = Vec::with_capacity(n * nt);
    let mut resp: Vec<Vec<f32>> = vec![Vec::with_capacity(n * nt); c_resp.len()];
    let mut meta: Vec<Vec<f64>> = vec![Vec::with_capacity(n); META.len()];
    for (id, r) in &records {
        if r.t.len() != nt {
            return Err(DatasetError::Shape {
                array: format!("record {id} (from line {})", r.first_line),
                expected: format!("{nt} time steps like record {id0}"),
                got: format!("{} time steps", r.t.len()),
            });
        }
        if let Some(i) = (0..nt).find(|&i| (r.t[i] - t[i]).abs() > TIME_GRID_RTOL * dt.abs()) {
            return Err(DatasetError::TimeGrid(format!(
                "record {id} has t = {} s at step {i}, record {id0} has {} s",
                r.t[i], t[i]
            )));
        }
        eta.extend_from_slice(&r.eta);
        for (k, v) in r.resp.iter().enumerate() {
            resp[k].extend_from_slice(v);
        }
        for k in 0..META.len() {
            if META[k] == "split" && c_meta[k].is_some() && r.meta[k].is_none() {
                return Err(DatasetError::InvalidValue {
                    array: "split".into(),
                    position: format!("record {id} (from line {})", r.first_line),
                    message: "no split code given".into(),
                });
            }
            let default = if META[k] == "seed" { -1.0 } else { 0.0 };
            meta[k].push(r.meta[k].unwrap_or(default));
        }
    }
    let mut a = Arrays::new();
    a.insert("t".into(), NdArray::f64(vec![nt], t)?);
    a.insert("eta".into(), NdArray::f32(vec![n, nt], eta)?);
    for ((r, _), v) in c_resp.iter().zip(resp) {
        a.insert(r.name().into(), NdArray::f32(vec![n, nt], v)?);
    }
    // META order: hs, tz, seed, split, then the six ic columns.
    let mut meta = meta.into_iter();
    let mut next = || meta.next().unwrap_or_default();
    for (k, name) in ["hs", "tz", "seed", "split"].into_iter().enumerate() {
        let v = next();
        if c_meta[k].is_some() {
            a.insert(name.into(), NdArray::f64(vec![n], v)?);
        }
    }
    if c_meta[4..].iter().any(Option::is_some) {
        let cols: Vec<Vec<f64>> = (0..6).map(|_| next()).collect();
        let ic: Vec<f32> = (0..n)
            .flat_map(|i| cols.iter().map(move |c| c[i] as f32))
            .collect();
        a.insert("ic".into(), NdArray::new(vec![n, 6], ArrayData::F32(ic))?);
    }
    dataset_from_arrays(a)
}

/// The CSV layout of a validated dataset, every column written, per-record values repeated on
/// each line. Numbers use the shortest text that reads back to the same float.
pub fn to_csv(ds: &Dataset) -> Result<String> {
    validate(ds)?;
    let mut out = String::new();
    let nt = ds.nt();
    out.push_str("record,t,eta");
    for r in ds.responses.keys() {
        out.push(',');
        out.push_str(r.name());
    }
    let has_split = ds.split.is_some();
    for m in META {
        if m != "split" || has_split {
            out.push(',');
            out.push_str(m);
        }
    }
    out.push('\n');
    for i in 0..ds.len() {
        let mut tail = format!(",{},{},{}", ds.hs[i], ds.tz[i], ds.seed[i]);
        if let Some(s) = &ds.split {
            let _ = write!(tail, ",{}", s[i]);
        }
        for v in &ds.ic[i * 6..i * 6 + 6] {
            let _ = write!(tail, ",{v}");
        }
        for j in 0..nt {
            let _ = write!(out, "{i},{},{}", ds.t[j], ds.eta[i * nt + j]);
            for a in ds.responses.values() {
                let _ = write!(out, ",{}", a[i * nt + j]);
            }
            out.push_str(&tail);
            out.push('\n');
        }
    }
    Ok(out)
}
