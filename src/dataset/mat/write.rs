//! The level-5 writer: little-endian, one miMATRIX per variable, optionally inside miCOMPRESSED.

use std::io::Write;

use flate2::write::ZlibEncoder;

use super::super::arrays::dataset_to_arrays;
use super::super::error::{DatasetError, Result};
use super::super::npy::{fortran_to_c, ArrayData, NdArray};
use super::super::validate::validate;
use super::super::Dataset;
use super::*;

fn push_u32(out: &mut Vec<u8>, x: u32) {
    out.extend_from_slice(&x.to_le_bytes());
}

fn push_sub(out: &mut Vec<u8>, ty: u32, data: &[u8]) {
    push_u32(out, ty);
    push_u32(out, data.len() as u32);
    out.extend_from_slice(data);
    out.resize(out.len().div_ceil(8) * 8, 0);
}

fn matrix_element(name: &str, a: &NdArray) -> Result<Vec<u8>> {
    let dims: Vec<usize> = match a.shape.as_slice() {
        [] => vec![1, 1],
        [k] => vec![1, *k],
        s => s.to_vec(),
    };
    let mut rev = dims.clone();
    rev.reverse();
    let (class, flag, ty, data): (u32, u32, u32, Vec<u8>) = match &a.data {
        ArrayData::F64(v) => (
            MX_DOUBLE,
            0,
            MI_DOUBLE,
            fortran_to_c(v, &rev)
                .iter()
                .flat_map(|x| x.to_le_bytes())
                .collect(),
        ),
        ArrayData::F32(v) => (
            MX_SINGLE,
            0,
            MI_SINGLE,
            fortran_to_c(v, &rev)
                .iter()
                .flat_map(|x| x.to_le_bytes())
                .collect(),
        ),
        ArrayData::I64(v) => (
            MX_INT64,
            0,
            MI_INT64,
            fortran_to_c(v, &rev)
                .iter()
                .flat_map(|x| x.to_le_bytes())
                .collect(),
        ),
        ArrayData::I32(v) => (
            MX_INT32,
            0,
            MI_INT32,
            fortran_to_c(v, &rev)
                .iter()
                .flat_map(|x| x.to_le_bytes())
                .collect(),
        ),
        ArrayData::U8(v) => (MX_UINT8, 0, MI_UINT8, fortran_to_c(v, &rev)),
        ArrayData::Bool(v) => (
            MX_UINT8,
            FLAG_LOGICAL,
            MI_UINT8,
            fortran_to_c(v, &rev).iter().map(|&b| b as u8).collect(),
        ),
    };
    if data.len() > u32::MAX as usize - 64 {
        return Err(DatasetError::TooLarge {
            what: format!("variable `{name}` for a level-5 .mat file"),
            needed: data.len() as u64,
            limit: u32::MAX as u64 - 64,
        });
    }
    let mut content = Vec::with_capacity(data.len() + 64);
    let mut flags = Vec::new();
    push_u32(&mut flags, class | flag);
    push_u32(&mut flags, 0);
    push_sub(&mut content, MI_UINT32, &flags);
    let mut d = Vec::new();
    for &k in &dims {
        let k = i32::try_from(k).map_err(|_| DatasetError::TooLarge {
            what: format!("dimension of `{name}`"),
            needed: k as u64,
            limit: i32::MAX as u64,
        })?;
        d.extend_from_slice(&k.to_le_bytes());
    }
    push_sub(&mut content, MI_INT32, &d);
    push_sub(&mut content, MI_INT8, name.as_bytes());
    push_sub(&mut content, ty, &data);
    let mut el = Vec::with_capacity(content.len() + 8);
    push_u32(&mut el, MI_MATRIX);
    push_u32(&mut el, content.len() as u32);
    el.extend_from_slice(&content);
    Ok(el)
}

/// Writes numeric arrays as a little-endian level-5 .mat file (1-D arrays become [1, k] rows,
/// as `scipy.io.savemat` does), each variable zlib-compressed if `compress`. Deterministic.
pub fn write_mat(vars: &[(&str, &NdArray)], compress: bool) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut text =
        b"MATLAB 5.0 MAT-file, Platform: seakeep, Created on: Thu Jan  1 00:00:00 1970".to_vec();
    text.resize(116, b' ');
    out.extend_from_slice(&text);
    out.extend_from_slice(&[0u8; 8]);
    out.extend_from_slice(&0x0100u16.to_le_bytes());
    out.extend_from_slice(b"IM");
    for (name, a) in vars {
        let el = matrix_element(name, a)?;
        if compress {
            let mut z = ZlibEncoder::new(Vec::new(), flate2::Compression::new(6));
            let packed = z
                .write_all(&el)
                .and_then(|_| z.finish())
                .map_err(|e| DatasetError::Invalid(format!("cannot compress `{name}`: {e}")))?;
            push_u32(&mut out, MI_COMPRESSED);
            push_u32(&mut out, packed.len() as u32);
            out.extend_from_slice(&packed);
        } else {
            out.extend_from_slice(&el);
        }
    }
    Ok(out)
}

/// A validated dataset as .mat with the seakeep array names (dtypes kept: records single, t double).
pub fn dataset_to_mat(ds: &Dataset, compress: bool) -> Result<Vec<u8>> {
    validate(ds)?;
    let arrays = dataset_to_arrays(ds);
    let refs: Vec<(&str, &NdArray)> = arrays.iter().map(|(n, a)| (n.as_str(), a)).collect();
    write_mat(&refs, compress)
}
