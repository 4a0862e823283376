//! The `.npz` container: a zip archive of `.npy` members named `<array>.npy`, stored or deflated, as
//! written by `numpy.savez` / `numpy.savez_compressed`. Reading is bounded by [`Limits`]: the
//! number of members and the total decoded bytes (a zip bomb stops at the limit, whatever sizes
//! the archive declares). Writing is deterministic: fixed member order, timestamps
//! (1980-01-01 00:00), permissions and deflate level, so the same arrays give the same bytes.

use std::collections::BTreeMap;
use std::io::{Cursor, Read, Write};

use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, DateTime, ZipArchive, ZipWriter};

use super::error::{malformed, DatasetError, Result};
use super::npy::{read_npy, write_npy, NdArray};
use super::Limits;

const FMT: &str = "npz";
/// Allowance for one member's `.npy` header on top of its payload budget.
const HEADER_ALLOWANCE: u64 = 1 << 20;

/// Member compression of a written `.npz`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    /// `numpy.savez`: fastest, and float data barely compresses anyway.
    #[default]
    Stored,
    /// `numpy.savez_compressed` (deflate level 6).
    Deflated,
}

fn zip_err(e: zip::result::ZipError) -> DatasetError {
    malformed(FMT, format!("not a readable zip archive: {e}"))
}

/// Reads every `<name>.npy` member of an `.npz` into a map keyed by `<name>`. Members that are
/// not `.npy` files are ignored; an archive without any `.npy` member is an error.
pub fn read_npz_arrays(bytes: &[u8], limits: &Limits) -> Result<BTreeMap<String, NdArray>> {
    let mut zip = ZipArchive::new(Cursor::new(bytes)).map_err(zip_err)?;
    if zip.len() > limits.max_entries {
        return Err(DatasetError::TooLarge {
            what: format!("archive with {} members", zip.len()),
            needed: zip.len() as u64,
            limit: limits.max_entries as u64,
        });
    }
    let mut budget = limits.max_bytes;
    let mut out = BTreeMap::new();
    let mut other = Vec::new();
    for i in 0..zip.len() {
        let mut member = zip.by_index(i).map_err(zip_err)?;
        let name = member.name().to_string();
        let Some(key) = name.strip_suffix(".npy") else {
            other.push(name);
            continue;
        };
        if member.is_dir() {
            continue;
        }
        // Never trust the declared size: read at most budget + header, then judge.
        let cap = budget.saturating_add(HEADER_ALLOWANCE);
        let mut buf = Vec::new();
        (&mut member)
            .take(cap.saturating_add(1))
            .read_to_end(&mut buf)
            .map_err(|e| malformed(FMT, format!("member {name}: {e}")))?;
        if buf.len() as u64 > cap {
            return Err(DatasetError::TooLarge {
                what: format!("decompressed member {name}"),
                needed: buf.len() as u64,
                limit: limits.max_bytes,
            });
        }
        let arr = read_npy(&buf, budget).map_err(|e| in_member(e, &name))?;
        budget = budget.saturating_sub(buf.len() as u64);
        if out.insert(key.to_string(), arr).is_some() {
            return Err(malformed(FMT, format!("member {name} appears twice")));
        }
    }
    if out.is_empty() {
        return Err(malformed(
            FMT,
            format!("the zip archive holds no .npy arrays (members: {other:?})"),
        ));
    }
    Ok(out)
}

/// Prefixes npy errors with the member they came from.
fn in_member(e: DatasetError, name: &str) -> DatasetError {
    match e {
        DatasetError::Malformed { message, .. } => {
            malformed(FMT, format!("member {name}: {message}"))
        }
        DatasetError::Unsupported { message, .. } => DatasetError::Unsupported {
            format: FMT,
            message: format!("member {name}: {message}"),
        },
        DatasetError::TooLarge {
            what,
            needed,
            limit,
        } => DatasetError::TooLarge {
            what: format!("member {name}: {what}"),
            needed,
            limit,
        },
        other => other,
    }
}

/// Writes `arrays` (in the given order) as an `.npz` byte string.
pub fn write_npz_arrays(arrays: &[(&str, &NdArray)], compression: Compression) -> Result<Vec<u8>> {
    let mut zw = ZipWriter::new(Cursor::new(Vec::new()));
    for (name, arr) in arrays {
        let npy = write_npy(arr);
        let (method, level) = match compression {
            Compression::Stored => (CompressionMethod::Stored, None),
            Compression::Deflated => (CompressionMethod::Deflated, Some(6)),
        };
        let opts = SimpleFileOptions::default()
            .compression_method(method)
            .compression_level(level)
            .last_modified_time(DateTime::default())
            .unix_permissions(0o644)
            .large_file(npy.len() as u64 >= u32::MAX as u64);
        zw.start_file(format!("{name}.npy"), opts)
            .map_err(|e| DatasetError::Invalid(format!("cannot write npz member {name}: {e}")))?;
        zw.write_all(&npy)
            .map_err(|e| DatasetError::Invalid(format!("cannot write npz member {name}: {e}")))?;
    }
    let cursor = zw
        .finish()
        .map_err(|e| DatasetError::Invalid(format!("cannot finish npz archive: {e}")))?;
    Ok(cursor.into_inner())
}
