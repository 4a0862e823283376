//! The level-5 element parser: tags (normal and small format), miMATRIX, miCOMPRESSED, all
//! numeric element types in either byte order, column-major → row-major.

use std::io::Read;

use flate2::read::ZlibDecoder;

use super::super::arrays::Arrays;
use super::super::error::{malformed, unsupported, DatasetError, Result};
use super::super::npy::{ArrayData, NdArray};
use super::super::Limits;
use super::*;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Endian {
    Little,
    Big,
}

fn u32_at(b: &[u8], pos: usize, e: Endian) -> Option<u32> {
    let s = b.get(pos..pos.checked_add(4)?)?;
    let a = [s[0], s[1], s[2], s[3]];
    Some(match e {
        Endian::Little => u32::from_le_bytes(a),
        Endian::Big => u32::from_be_bytes(a),
    })
}

struct Element<'a> {
    ty: u32,
    data: &'a [u8],
}

/// The element at `*pos` (normal or small format), advancing past its padding.
fn next_element<'a>(b: &'a [u8], pos: &mut usize, e: Endian) -> Result<Option<Element<'a>>> {
    if *pos >= b.len() {
        return Ok(None);
    }
    if b.len() - *pos < 8 {
        if b[*pos..].iter().all(|&x| x == 0) {
            return Ok(None);
        }
        return Err(malformed(
            FMT,
            format!("truncated element tag at byte {}", *pos),
        ));
    }
    let a = u32_at(b, *pos, e).unwrap_or(0);
    if a >> 16 != 0 {
        // Small data element: type and size share the first word, data in the second.
        let (ty, n) = (a & 0xffff, (a >> 16) as usize);
        if n > 4 {
            return Err(malformed(
                FMT,
                format!("small element of {n} bytes at byte {}", *pos),
            ));
        }
        let data = &b[*pos + 4..*pos + 4 + n];
        *pos += 8;
        return Ok(Some(Element { ty, data }));
    }
    let n = u32_at(b, *pos + 4, e).unwrap_or(0) as usize;
    let start = *pos + 8;
    let end = start
        .checked_add(n)
        .filter(|&end| end <= b.len())
        .ok_or_else(|| {
            malformed(
                FMT,
                format!(
                    "truncated element at byte {}: it declares {n} bytes, {} remain",
                    *pos,
                    b.len() - start
                ),
            )
        })?;
    let next = if a == MI_COMPRESSED {
        end
    } else {
        end.div_ceil(8).saturating_mul(8)
    };
    *pos = next.min(b.len());
    Ok(Some(Element {
        ty: a,
        data: &b[start..end],
    }))
}

/// Reads every numeric matrix of a level-5 .mat file, in C order, keyed by variable name.
/// Non-numeric variables (cell, struct, char, sparse, object) are skipped.
pub fn read_mat_arrays(bytes: &[u8], limits: &Limits) -> Result<Arrays> {
    if bytes.starts_with(b"\x89HDF")
        || (bytes.len() > 516 && &bytes[512..516] == b"\x89HDF")
        || bytes.starts_with(b"MATLAB 7.3")
    {
        return Err(unsupported(
            FMT,
            "MATLAB v7.3 (HDF5) files; re-save with save(..., '-v7') or convert to .npz",
        ));
    }
    if bytes.len() < 128 || !bytes.starts_with(b"MATLAB") {
        return Err(malformed(
            FMT,
            "not a MATLAB level-5 file (no 128-byte 'MATLAB 5.0 MAT-file' header)",
        ));
    }
    let e = match &bytes[126..128] {
        b"IM" => Endian::Little,
        b"MI" => Endian::Big,
        other => {
            return Err(malformed(
                FMT,
                format!("bad endian indicator {other:?} (expected IM or MI)"),
            ))
        }
    };
    let mut budget = limits.max_bytes;
    // Inflated bytes are charged separately, so many small bombs cannot add up either.
    let mut inflate_budget = limits.max_bytes;
    let mut out = Arrays::new();
    let mut pos = 128;
    while let Some(el) = next_element(bytes, &mut pos, e)? {
        match el.ty {
            MI_MATRIX => add_matrix(el.data, e, &mut budget, limits, &mut out)?,
            MI_COMPRESSED => {
                let inner = inflate(el.data, inflate_budget)?;
                inflate_budget = inflate_budget.saturating_sub(inner.len() as u64);
                let mut p = 0;
                while let Some(el) = next_element(&inner, &mut p, e)? {
                    if el.ty == MI_MATRIX {
                        add_matrix(el.data, e, &mut budget, limits, &mut out)?;
                    }
                }
            }
            _ => {}
        }
    }
    Ok(out)
}

fn inflate(data: &[u8], budget: u64) -> Result<Vec<u8>> {
    let cap = budget;
    let mut out = Vec::new();
    ZlibDecoder::new(data)
        .take(cap.saturating_add(1))
        .read_to_end(&mut out)
        .map_err(|err| malformed(FMT, format!("corrupt miCOMPRESSED element: {err}")))?;
    if out.len() as u64 > cap {
        return Err(DatasetError::TooLarge {
            what: "decompressed .mat variable".into(),
            needed: out.len() as u64,
            limit: budget,
        });
    }
    Ok(out)
}

fn add_matrix(
    content: &[u8],
    e: Endian,
    budget: &mut u64,
    limits: &Limits,
    out: &mut Arrays,
) -> Result<()> {
    let mut p = 0;
    let mut sub = |what: &str| -> Result<Element<'_>> {
        next_element(content, &mut p, e)?
            .ok_or_else(|| malformed(FMT, format!("matrix element without its {what}")))
    };
    let flags = sub("array flags")?;
    let fw = u32_at(flags.data, 0, e)
        .filter(|_| flags.ty == MI_UINT32)
        .ok_or_else(|| malformed(FMT, "bad array-flags subelement"))?;
    let class = fw & 0xff;
    let dims_el = sub("dimensions")?;
    if dims_el.ty != MI_INT32 || dims_el.data.len() % 4 != 0 {
        return Err(malformed(FMT, "bad dimensions subelement"));
    }
    let mut dims = Vec::new();
    for k in 0..dims_el.data.len() / 4 {
        let d = u32_at(dims_el.data, 4 * k, e).unwrap_or(0) as i32;
        if d < 0 {
            return Err(malformed(FMT, format!("negative dimension {d}")));
        }
        dims.push(d as usize);
    }
    let name_el = sub("name")?;
    let name = String::from_utf8_lossy(name_el.data).into_owned();
    if !(MX_DOUBLE..=MX_UINT64).contains(&class) {
        return Ok(()); // cell, struct, object, char, sparse: not array data
    }
    if fw & FLAG_COMPLEX != 0 {
        return Err(unsupported(FMT, format!("variable `{name}` is complex")));
    }
    let count = dims
        .iter()
        .try_fold(1u64, |a, &d| a.checked_mul(d as u64))
        .ok_or_else(|| malformed(FMT, format!("variable `{name}`: dimensions overflow")))?;
    let class_size: u64 = match class {
        MX_DOUBLE | MX_INT64 | MX_UINT64 => 8,
        MX_SINGLE | MX_INT32 => 4,
        MX_UINT8 | MX_INT8 => 1,
        _ => 8,
    };
    let needed = count.saturating_mul(class_size);
    if needed > *budget {
        return Err(DatasetError::TooLarge {
            what: format!("variable `{name}` of dimensions {dims:?}"),
            needed,
            limit: limits.max_bytes,
        });
    }
    if out.len() >= limits.max_entries {
        return Err(DatasetError::TooLarge {
            what: "number of .mat variables".into(),
            needed: out.len() as u64 + 1,
            limit: limits.max_entries as u64,
        });
    }
    let real = sub("real part")?;
    let raw = decode_raw(real.ty, real.data, e, &name)?;
    if raw.len() as u64 != count {
        return Err(malformed(
            FMT,
            format!(
                "variable `{name}`: dimensions {dims:?} need {count} values, its data holds {}",
                raw.len()
            ),
        ));
    }
    let data = match (class, raw) {
        (MX_DOUBLE, r) => ArrayData::F64(r.into_f64()),
        (MX_SINGLE, r) => ArrayData::F32(r.into_f64().into_iter().map(|x| x as f32).collect()),
        (MX_UINT8, r) => ArrayData::U8(r.into_int(&name)?.into_iter().map(|x| x as u8).collect()),
        (_, r) => ArrayData::I64(r.into_int(&name)?),
    };
    let data = data.fortran_to_c(&dims);
    *budget -= needed;
    out.insert(name, NdArray { shape: dims, data });
    Ok(())
}

enum Raw {
    F(Vec<f64>),
    I(Vec<i64>),
}

impl Raw {
    fn len(&self) -> usize {
        match self {
            Raw::F(v) => v.len(),
            Raw::I(v) => v.len(),
        }
    }
    fn into_f64(self) -> Vec<f64> {
        match self {
            Raw::F(v) => v,
            Raw::I(v) => v.into_iter().map(|x| x as f64).collect(),
        }
    }
    fn into_int(self, name: &str) -> Result<Vec<i64>> {
        match self {
            Raw::I(v) => Ok(v),
            Raw::F(v) => v
                .into_iter()
                .map(|x| {
                    if x.fract() == 0.0 && x.abs() < 9.2e18 {
                        Ok(x as i64)
                    } else {
                        Err(malformed(
                            FMT,
                            format!("integer variable `{name}` holds {x}"),
                        ))
                    }
                })
                .collect(),
        }
    }
}

macro_rules! words {
    ($d:expr, $t:ty, $n:literal, $e:expr) => {
        $d.chunks_exact($n).map(|c| {
            let mut b = [0u8; $n];
            b.copy_from_slice(c);
            match $e {
                Endian::Little => <$t>::from_le_bytes(b),
                Endian::Big => <$t>::from_be_bytes(b),
            }
        })
    };
}

fn decode_raw(ty: u32, d: &[u8], e: Endian, name: &str) -> Result<Raw> {
    let size = match ty {
        MI_INT8 | MI_UINT8 => 1,
        MI_INT16 | MI_UINT16 => 2,
        MI_INT32 | MI_UINT32 | MI_SINGLE => 4,
        MI_DOUBLE | MI_INT64 | MI_UINT64 => 8,
        _ => {
            return Err(unsupported(
                FMT,
                format!("variable `{name}`: data element type {ty}"),
            ))
        }
    };
    if !d.len().is_multiple_of(size) {
        return Err(malformed(
            FMT,
            format!(
                "variable `{name}`: {} data bytes are not whole values",
                d.len()
            ),
        ));
    }
    Ok(match ty {
        MI_INT8 => Raw::I(d.iter().map(|&x| x as i8 as i64).collect()),
        MI_UINT8 => Raw::I(d.iter().map(|&x| x as i64).collect()),
        MI_INT16 => Raw::I(words!(d, i16, 2, e).map(i64::from).collect()),
        MI_UINT16 => Raw::I(words!(d, u16, 2, e).map(i64::from).collect()),
        MI_INT32 => Raw::I(words!(d, i32, 4, e).map(i64::from).collect()),
        MI_UINT32 => Raw::I(words!(d, u32, 4, e).map(i64::from).collect()),
        MI_INT64 => Raw::I(words!(d, i64, 8, e).collect()),
        MI_UINT64 => Raw::I(
            words!(d, u64, 8, e)
                .map(|x| {
                    i64::try_from(x)
                        .map_err(|_| malformed(FMT, format!("`{name}` holds uint64 {x}")))
                })
                .collect::<Result<_>>()?,
        ),
        MI_SINGLE => Raw::F(words!(d, f32, 4, e).map(f64::from).collect()),
        _ => Raw::F(words!(d, f64, 8, e).collect()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-built element in either byte order: MATLAB itself writes files we cannot produce
    /// with scipy (big-endian, doubles stored as small integer types, small-format names).
    fn el(big: bool, ty: u32, data: &[u8]) -> Vec<u8> {
        let w = |x: u32| {
            if big {
                x.to_be_bytes()
            } else {
                x.to_le_bytes()
            }
        };
        let mut out = Vec::new();
        if data.len() <= 4 && ty != MI_MATRIX {
            out.extend_from_slice(&w(((data.len() as u32) << 16) | ty));
            let mut d = data.to_vec();
            d.resize(4, 0);
            out.extend_from_slice(&d);
        } else {
            out.extend_from_slice(&w(ty));
            out.extend_from_slice(&w(data.len() as u32));
            out.extend_from_slice(data);
            out.resize(out.len().div_ceil(8) * 8, 0);
        }
        out
    }

    fn file(big: bool, class: u32, dims: [i32; 2], name: &str, ty: u32, data: &[u8]) -> Vec<u8> {
        let w = |x: u32| {
            if big {
                x.to_be_bytes()
            } else {
                x.to_le_bytes()
            }
        };
        let mut flags = w(class).to_vec();
        flags.extend_from_slice(&[0; 4]);
        let dims: Vec<u8> = dims.iter().flat_map(|&d| w(d as u32)).collect();
        let mut content = el(big, MI_UINT32, &flags);
        content.extend(el(big, MI_INT32, &dims));
        content.extend(el(big, MI_INT8, name.as_bytes()));
        content.extend(el(big, ty, data));
        let mut out = b"MATLAB 5.0 MAT-file".to_vec();
        out.resize(124, b' ');
        out.extend_from_slice(if big { &[0x01, 0x00] } else { &[0x00, 0x01] });
        out.extend_from_slice(if big { b"MI" } else { b"IM" });
        out.extend(el(big, MI_MATRIX, &content));
        out
    }

    #[test]
    fn big_endian_double_matrix_in_column_major_order() {
        // [[1, 2, 3], [4, 5, 6]] column-major: 1 4 2 5 3 6.
        let data: Vec<u8> = [1.0f64, 4.0, 2.0, 5.0, 3.0, 6.0]
            .iter()
            .flat_map(|x| x.to_be_bytes())
            .collect();
        let b = file(true, MX_DOUBLE, [2, 3], "eta", MI_DOUBLE, &data);
        let a = read_mat_arrays(&b, &Limits::default()).unwrap();
        assert_eq!(a["eta"].shape, [2, 3]);
        assert_eq!(
            a["eta"].data,
            ArrayData::F64(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
        );
    }

    #[test]
    fn doubles_stored_as_small_integers_and_skipped_classes() {
        // MATLAB saves integral doubles as miUINT8 / miINT16 to save space.
        let b = file(false, MX_DOUBLE, [1, 3], "hs", MI_UINT8, &[5, 3, 200]);
        let a = read_mat_arrays(&b, &Limits::default()).unwrap();
        assert_eq!(a["hs"].data, ArrayData::F64(vec![5.0, 3.0, 200.0]));
        let d: Vec<u8> = [-2i16, 7].iter().flat_map(|x| x.to_le_bytes()).collect();
        let b = file(false, MX_SINGLE, [2, 1], "x", MI_INT16, &d);
        let a = read_mat_arrays(&b, &Limits::default()).unwrap();
        assert_eq!(a["x"].data, ArrayData::F32(vec![-2.0, 7.0]));
        // A char array is not data: skipped, not an error.
        let b = file(false, 4, [1, 2], "note", MI_UINT8, b"hi");
        assert!(read_mat_arrays(&b, &Limits::default()).unwrap().is_empty());
        // Complex is refused by name.
        let b = file(
            false,
            MX_DOUBLE | FLAG_COMPLEX,
            [1, 1],
            "z",
            MI_DOUBLE,
            &[0; 8],
        );
        let e = read_mat_arrays(&b, &Limits::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("`z` is complex"), "{e}");
    }
}
