//! The `.npy` array format (NEP 1, versions 1.0, 2.0 and 3.0): header parsing, the dtypes
//! `f4 f8 i8 i4 u1 b1` in either byte order, and C or Fortran order. Arrays always come out in
//! C (row-major) order; the writer emits version 1.0 (2.0 for huge headers), little-endian, C order.
//!
//! Hostile headers are refused before any allocation: the element count is computed with checked
//! arithmetic and compared with the caller's byte limit and with the bytes actually present.

use super::error::{malformed, shape_str, unsupported, DatasetError, Result};

const MAGIC: &[u8; 6] = b"\x93NUMPY";
/// Longest header accepted (numpy itself refuses headers over 10 KB by default).
const MAX_HEADER_LEN: usize = 1 << 20;
const FMT: &str = "npy";

/// Typed element storage of an [`NdArray`], always in C order.
#[derive(Debug, Clone, PartialEq)]
pub enum ArrayData {
    F32(Vec<f32>),
    F64(Vec<f64>),
    I64(Vec<i64>),
    I32(Vec<i32>),
    U8(Vec<u8>),
    Bool(Vec<bool>),
}

/// An n-dimensional array in C (row-major) order. `shape.iter().product() == data.len()`.
#[derive(Debug, Clone, PartialEq)]
pub struct NdArray {
    pub shape: Vec<usize>,
    pub data: ArrayData,
}

impl ArrayData {
    pub fn len(&self) -> usize {
        match self {
            ArrayData::F32(v) => v.len(),
            ArrayData::F64(v) => v.len(),
            ArrayData::I64(v) => v.len(),
            ArrayData::I32(v) => v.len(),
            ArrayData::U8(v) => v.len(),
            ArrayData::Bool(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// numpy's name of the element type.
    pub fn dtype_name(&self) -> &'static str {
        match self {
            ArrayData::F32(_) => "float32",
            ArrayData::F64(_) => "float64",
            ArrayData::I64(_) => "int64",
            ArrayData::I32(_) => "int32",
            ArrayData::U8(_) => "uint8",
            ArrayData::Bool(_) => "bool",
        }
    }
    fn descr(&self) -> &'static str {
        match self {
            ArrayData::F32(_) => "<f4",
            ArrayData::F64(_) => "<f8",
            ArrayData::I64(_) => "<i8",
            ArrayData::I32(_) => "<i4",
            ArrayData::U8(_) => "|u1",
            ArrayData::Bool(_) => "|b1",
        }
    }
}

impl NdArray {
    pub fn new(shape: Vec<usize>, data: ArrayData) -> Result<NdArray> {
        let n = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
        if n != Some(data.len()) {
            return Err(DatasetError::Invalid(format!(
                "array of shape {} cannot hold {} elements",
                shape_str(&shape),
                data.len()
            )));
        }
        Ok(NdArray { shape, data })
    }
    pub fn f32(shape: Vec<usize>, v: Vec<f32>) -> Result<NdArray> {
        NdArray::new(shape, ArrayData::F32(v))
    }
    pub fn f64(shape: Vec<usize>, v: Vec<f64>) -> Result<NdArray> {
        NdArray::new(shape, ArrayData::F64(v))
    }
    pub fn len(&self) -> usize {
        self.data.len()
    }
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

/// Element type and byte order of a header's `descr`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    F4,
    F8,
    I8,
    I4,
    U1,
    B1,
}

impl Kind {
    fn size(self) -> usize {
        match self {
            Kind::F4 | Kind::I4 => 4,
            Kind::F8 | Kind::I8 => 8,
            Kind::U1 | Kind::B1 => 1,
        }
    }
}

fn parse_descr(descr: &str) -> Result<(Kind, bool)> {
    let bytes = descr.as_bytes();
    if bytes.len() < 2 {
        return Err(unsupported(FMT, format!("dtype descr '{descr}'")));
    }
    let little = match bytes[0] {
        b'<' | b'|' | b'=' => true,
        b'>' => false,
        _ => return Err(unsupported(FMT, format!("dtype descr '{descr}'"))),
    };
    let kind = match &descr[1..] {
        "f4" => Kind::F4,
        "f8" => Kind::F8,
        "i8" => Kind::I8,
        "i4" => Kind::I4,
        "u1" => Kind::U1,
        "b1" => Kind::B1,
        other => {
            return Err(unsupported(
                FMT,
                format!("dtype '{other}' (descr '{descr}'); supported: f4 f8 i8 i4 u1 b1"),
            ))
        }
    };
    Ok((kind, little))
}

/// A parsed `.npy` header.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyHeader {
    pub descr: String,
    pub fortran_order: bool,
    pub shape: Vec<usize>,
    /// Offset of the first data byte.
    pub data_offset: usize,
}

/// Parses the magic, version and header dict of an `.npy` byte string.
pub fn parse_header(bytes: &[u8]) -> Result<NpyHeader> {
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err(malformed(FMT, "missing the \\x93NUMPY magic"));
    }
    let (major, minor) = (bytes[6], bytes[7]);
    let (len, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(malformed(FMT, "truncated header length"));
            }
            let l = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
            (l as usize, 12)
        }
        _ => {
            return Err(unsupported(
                FMT,
                format!("format version {major}.{minor} (1.0, 2.0, 3.0 are read)"),
            ))
        }
    };
    if len > MAX_HEADER_LEN {
        return Err(malformed(
            FMT,
            format!("header length {len} is implausible"),
        ));
    }
    let end = start + len;
    let raw = bytes.get(start..end).ok_or_else(|| {
        malformed(
            FMT,
            format!("truncated header: needs {end} bytes, got {}", bytes.len()),
        )
    })?;
    // v1/v2 headers are latin-1 (ASCII in practice), v3 is UTF-8.
    let text = std::str::from_utf8(raw).map_err(|_| malformed(FMT, "header is not text"))?;
    let (descr, fortran_order, shape) = parse_dict(text)?;
    Ok(NpyHeader {
        descr,
        fortran_order,
        shape,
        data_offset: end,
    })
}

/// Reads a whole `.npy` byte string. `max_data_bytes` bounds the array's payload.
pub fn read_npy(bytes: &[u8], max_data_bytes: u64) -> Result<NdArray> {
    let h = parse_header(bytes)?;
    let (kind, little) = parse_descr(&h.descr)?;
    let count = h
        .shape
        .iter()
        .try_fold(1u64, |a, &d| a.checked_mul(d as u64))
        .ok_or_else(|| malformed(FMT, format!("shape {} overflows", shape_str(&h.shape))))?;
    let nbytes = count
        .checked_mul(kind.size() as u64)
        .ok_or_else(|| malformed(FMT, "array size overflows"))?;
    if nbytes > max_data_bytes {
        return Err(DatasetError::TooLarge {
            what: format!("array of shape {} ({})", shape_str(&h.shape), h.descr),
            needed: nbytes,
            limit: max_data_bytes,
        });
    }
    let payload = &bytes[h.data_offset..];
    if (payload.len() as u64) < nbytes {
        return Err(malformed(
            FMT,
            format!(
                "truncated data: shape {} of {} needs {nbytes} bytes, file holds {}",
                shape_str(&h.shape),
                h.descr,
                payload.len()
            ),
        ));
    }
    let payload = &payload[..nbytes as usize];
    let data = decode(kind, little, payload);
    let data = if h.fortran_order && h.shape.len() > 1 {
        data.fortran_to_c(&h.shape)
    } else {
        data
    };
    Ok(NdArray {
        shape: h.shape,
        data,
    })
}

macro_rules! decode_as {
    ($payload:expr, $t:ty, $n:literal, $little:expr) => {
        $payload
            .chunks_exact($n)
            .map(|c| {
                let mut b = [0u8; $n];
                b.copy_from_slice(c);
                if $little {
                    <$t>::from_le_bytes(b)
                } else {
                    <$t>::from_be_bytes(b)
                }
            })
            .collect()
    };
}

fn decode(kind: Kind, little: bool, p: &[u8]) -> ArrayData {
    match kind {
        Kind::F4 => ArrayData::F32(decode_as!(p, f32, 4, little)),
        Kind::F8 => ArrayData::F64(decode_as!(p, f64, 8, little)),
        Kind::I8 => ArrayData::I64(decode_as!(p, i64, 8, little)),
        Kind::I4 => ArrayData::I32(decode_as!(p, i32, 4, little)),
        Kind::U1 => ArrayData::U8(p.to_vec()),
        Kind::B1 => ArrayData::Bool(p.iter().map(|&b| b != 0).collect()),
    }
}

/// Appends each value of `v` as its `N` little-endian bytes (one copy per value).
fn put_le<T: Copy, const N: usize>(out: &mut Vec<u8>, v: &[T], bytes: impl Fn(T) -> [u8; N]) {
    for &x in v {
        out.extend_from_slice(&bytes(x));
    }
}

impl ArrayData {
    /// The same values, from Fortran (column-major) to C order for `shape`.
    pub(crate) fn fortran_to_c(self, shape: &[usize]) -> ArrayData {
        match self {
            ArrayData::F32(v) => ArrayData::F32(fortran_to_c(&v, shape)),
            ArrayData::F64(v) => ArrayData::F64(fortran_to_c(&v, shape)),
            ArrayData::I64(v) => ArrayData::I64(fortran_to_c(&v, shape)),
            ArrayData::I32(v) => ArrayData::I32(fortran_to_c(&v, shape)),
            ArrayData::U8(v) => ArrayData::U8(fortran_to_c(&v, shape)),
            ArrayData::Bool(v) => ArrayData::Bool(fortran_to_c(&v, shape)),
        }
    }
}

/// Reorders column-major (Fortran/MATLAB) data of `shape` into row-major order.
/// `data.len()` must equal the product of `shape` (callers guarantee it).
pub(crate) fn fortran_to_c<T: Copy>(data: &[T], shape: &[usize]) -> Vec<T> {
    let n = data.len();
    if shape.len() < 2 || n == 0 {
        return data.to_vec();
    }
    if let [r, c] = *shape {
        // The common case (MATLAB matrices, Fortran-ordered records): a plain transpose.
        let mut out = Vec::with_capacity(n);
        for i in 0..r {
            out.extend((0..c).map(|j| data[j * r + i]));
        }
        return out;
    }
    // Fortran stride of axis k = product of shape[..k].
    let mut fstride = vec![1usize; shape.len()];
    for k in 1..shape.len() {
        fstride[k] = fstride[k - 1] * shape[k - 1];
    }
    let mut out = Vec::with_capacity(n);
    let mut idx = vec![0usize; shape.len()];
    let mut off = 0usize;
    for _ in 0..n {
        out.push(data[off]);
        // Increment the C-order multi-index (last axis fastest), tracking the Fortran offset.
        for k in (0..shape.len()).rev() {
            idx[k] += 1;
            off += fstride[k];
            if idx[k] < shape[k] {
                break;
            }
            off -= fstride[k] * shape[k];
            idx[k] = 0;
        }
    }
    out
}

/// Serialises an array as `.npy` (version 1.0, or 2.0 if the header needs it), little-endian, C order.
pub fn write_npy(a: &NdArray) -> Vec<u8> {
    let shape = shape_str(&a.shape);
    let dict = format!(
        "{{'descr': '{}', 'fortran_order': False, 'shape': {}, }}",
        a.data.descr(),
        shape
    );
    // Pad with spaces so that magic + length + header (ending in '\n') is a multiple of 64.
    let v1 = (10 + dict.len() + 1).div_ceil(64) * 64 - 10 <= u16::MAX as usize;
    let prefix = if v1 { 10 } else { 12 };
    let total = (prefix + dict.len() + 1).div_ceil(64) * 64;
    let hlen = total - prefix;
    let mut out = Vec::with_capacity(total + a.len() * 8);
    out.extend_from_slice(MAGIC);
    if v1 {
        out.extend_from_slice(&[1, 0]);
        out.extend_from_slice(&(hlen as u16).to_le_bytes());
    } else {
        out.extend_from_slice(&[2, 0]);
        out.extend_from_slice(&(hlen as u32).to_le_bytes());
    }
    out.extend_from_slice(dict.as_bytes());
    out.resize(total - 1, b' ');
    out.push(b'\n');
    match &a.data {
        ArrayData::F32(v) => put_le(&mut out, v, |x| x.to_le_bytes()),
        ArrayData::F64(v) => put_le(&mut out, v, |x| x.to_le_bytes()),
        ArrayData::I64(v) => put_le(&mut out, v, |x| x.to_le_bytes()),
        ArrayData::I32(v) => put_le(&mut out, v, |x| x.to_le_bytes()),
        ArrayData::U8(v) => out.extend_from_slice(v),
        ArrayData::Bool(v) => out.extend(v.iter().map(|&b| b as u8)),
    }
    out
}

// ---- the header dict: a Python literal such as
// {'descr': '<f8', 'fortran_order': False, 'shape': (3, 4), }

#[derive(Debug, PartialEq)]
enum Tok {
    Punct(char),
    Str(String),
    Word(String),
}

fn tokenize(s: &str) -> Result<Vec<Tok>> {
    let mut toks = Vec::new();
    let mut it = s.chars().peekable();
    while let Some(&c) = it.peek() {
        if c.is_whitespace() {
            it.next();
        } else if "{}():,[]".contains(c) {
            toks.push(Tok::Punct(c));
            it.next();
        } else if c == '\'' || c == '"' {
            it.next();
            let mut v = String::new();
            loop {
                match it.next() {
                    Some(ch) if ch == c => break,
                    Some(ch) => v.push(ch),
                    None => return Err(malformed(FMT, "unterminated string in header")),
                }
            }
            toks.push(Tok::Str(v));
        } else if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
            let mut v = String::new();
            while let Some(&ch) = it.peek() {
                if ch.is_ascii_alphanumeric() || ch == '_' || ch == '-' {
                    v.push(ch);
                    it.next();
                } else {
                    break;
                }
            }
            toks.push(Tok::Word(v));
        } else {
            return Err(malformed(
                FMT,
                format!("unexpected character {c:?} in header"),
            ));
        }
    }
    Ok(toks)
}

fn parse_dict(text: &str) -> Result<(String, bool, Vec<usize>)> {
    let toks = tokenize(text)?;
    let mut i = 0usize;
    let bad = |m: &str| malformed(FMT, format!("header dict: {m} in {:?}", text.trim_end()));
    let expect = |i: &mut usize, c: char| -> Result<()> {
        match toks.get(*i) {
            Some(Tok::Punct(p)) if *p == c => {
                *i += 1;
                Ok(())
            }
            _ => Err(bad(&format!("expected '{c}'"))),
        }
    };
    expect(&mut i, '{')?;
    let (mut descr, mut fortran, mut shape) = (None, None, None);
    loop {
        if let Some(Tok::Punct('}')) = toks.get(i) {
            break;
        }
        let key = match toks.get(i) {
            Some(Tok::Str(k)) => k.clone(),
            _ => return Err(bad("expected a quoted key")),
        };
        i += 1;
        expect(&mut i, ':')?;
        match key.as_str() {
            "descr" => match toks.get(i) {
                Some(Tok::Str(d)) => {
                    descr = Some(d.clone());
                    i += 1;
                }
                Some(Tok::Punct('[')) => {
                    return Err(unsupported(FMT, "structured dtypes (descr is a list)"))
                }
                _ => return Err(bad("descr must be a string")),
            },
            "fortran_order" => match toks.get(i) {
                Some(Tok::Word(w)) if w == "True" => {
                    fortran = Some(true);
                    i += 1;
                }
                Some(Tok::Word(w)) if w == "False" => {
                    fortran = Some(false);
                    i += 1;
                }
                _ => return Err(bad("fortran_order must be True or False")),
            },
            "shape" => {
                expect(&mut i, '(')?;
                let mut dims = Vec::new();
                loop {
                    match toks.get(i) {
                        Some(Tok::Punct(')')) => {
                            i += 1;
                            break;
                        }
                        Some(Tok::Word(w)) => {
                            let w = w.strip_suffix('L').unwrap_or(w);
                            let d: usize = w
                                .parse()
                                .map_err(|_| bad(&format!("bad dimension '{w}'")))?;
                            dims.push(d);
                            i += 1;
                            match toks.get(i) {
                                Some(Tok::Punct(',')) => i += 1,
                                Some(Tok::Punct(')')) => {}
                                _ => return Err(bad("expected ',' or ')' in shape")),
                            }
                        }
                        _ => return Err(bad("bad shape tuple")),
                    }
                }
                shape = Some(dims);
            }
            other => return Err(bad(&format!("unknown key '{other}'"))),
        }
        match toks.get(i) {
            Some(Tok::Punct(',')) => i += 1,
            Some(Tok::Punct('}')) => {}
            _ => return Err(bad("expected ',' or '}'")),
        }
    }
    match (descr, fortran, shape) {
        (Some(d), Some(f), Some(s)) => Ok((d, f, s)),
        _ => Err(bad("needs descr, fortran_order and shape")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fortran_reorder_matches_hand_computed() {
        // A 2x3 matrix [[1,2,3],[4,5,6]] stored column-major is 1 4 2 5 3 6.
        let f = [1, 4, 2, 5, 3, 6];
        assert_eq!(fortran_to_c(&f, &[2, 3]), vec![1, 2, 3, 4, 5, 6]);
        // 2x2x2: element (i,j,k) stored at i + 2j + 4k.
        let f: Vec<usize> = (0..8).collect();
        let c = fortran_to_c(&f, &[2, 2, 2]);
        let mut want = Vec::new();
        for i in 0..2 {
            for j in 0..2 {
                for k in 0..2 {
                    want.push(i + 2 * j + 4 * k);
                }
            }
        }
        assert_eq!(c, want);
    }

    #[test]
    fn header_is_64_aligned_and_round_trips() {
        let a = NdArray::f32(vec![2, 3], vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
        let b = write_npy(&a);
        let h = parse_header(&b).unwrap();
        assert_eq!(h.data_offset % 64, 0);
        assert_eq!(read_npy(&b, 1 << 20).unwrap(), a);
    }

    #[test]
    fn huge_shape_refused_before_allocating() {
        let dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000, 1000000), }";
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend_from_slice(&(dict.len() as u16).to_le_bytes());
        b.extend_from_slice(dict.as_bytes());
        match read_npy(&b, 1 << 30) {
            Err(DatasetError::TooLarge { needed, .. }) => assert_eq!(needed, 8_000_000_000_000),
            other => panic!("expected TooLarge, got {other:?}"),
        }
    }
}
