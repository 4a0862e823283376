//! Readers for WAMIT output files (.1, .3/.4, .hst, .9 and the IALTFRC = 2 .frc), returning the
//! non-dimensional rows as written; `platform.rs` dimensionalises them. Layouts follow the WAMIT User
//! Manual ("Output files") and OpenFAST HydroDyn's WAMIT.f90. Errors name the file and the line.
use super::SeaError;

/// One row of a .1 file: PER I J Abar [Bbar]. PER = -1 is omega = 0, PER = 0 is omega = infinity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadiationRow {
    pub period_s: f64,
    pub i: usize,
    pub j: usize,
    pub a_bar: f64,
    pub b_bar: f64,
}

/// One row of a .3 (excitation) or .4 (RAO) file: PER BETA I |X| phase Re Im.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResponseRow {
    pub period_s: f64,
    pub beta_deg: f64,
    pub i: usize,
    pub re: f64,
    pub im: f64,
}

/// One row of a .8/.9 mean-drift file: PER BETA1 BETA2 I |F| phase Re Im (I < 0 rows skipped).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriftRow {
    pub period_s: f64,
    pub beta1_deg: f64,
    pub beta2_deg: f64,
    pub i: usize,
    pub re: f64,
}

/// The .frc file with IALTFRC = 2: rho, CG, then mass, external damping and external stiffness
/// matrices, each preceded by a 0/1 flag (0 = absent, i.e. zero).
#[derive(Debug, Clone, PartialEq)]
pub struct FrcData {
    pub rho_kg_m3: f64,
    pub cg_m: [f64; 3],
    pub mass: [[f64; 6]; 6],
    pub external_damping: [[f64; 6]; 6],
    pub external_stiffness: [[f64; 6]; 6],
}

fn number(file: &str, line: usize, tok: &str) -> Result<f64, SeaError> {
    tok.replace(['D', 'd'], "E")
        .parse::<f64>()
        .map_err(|_| SeaError::Parse {
            file: file.to_string(),
            line,
            message: format!("expected a number, found '{tok}'"),
        })
}

fn index(file: &str, line: usize, tok: &str) -> Result<i64, SeaError> {
    let v = number(file, line, tok)?;
    if v.fract() != 0.0 {
        return Err(SeaError::Parse {
            file: file.to_string(),
            line,
            message: format!("expected an integer mode index, found '{tok}'"),
        });
    }
    Ok(v as i64)
}

/// One non-blank line of a WAMIT table: its tokens, and the file and line number its errors name.
struct Row<'a> {
    file: &'a str,
    line: usize,
    toks: Vec<&'a str>,
}

impl Row<'_> {
    fn number(&self, k: usize) -> Result<f64, SeaError> {
        number(self.file, self.line, self.toks[k])
    }

    fn mode(&self, k: usize) -> Result<usize, SeaError> {
        mode(self.file, self.line, self.toks[k])
    }

    fn index(&self, k: usize) -> Result<i64, SeaError> {
        index(self.file, self.line, self.toks[k])
    }
}

/// The non-blank lines of a table whose rows have at least `n` columns (`layout` names them for the
/// error of a shorter one).
fn table<'a>(
    file: &'a str,
    text: &'a str,
    n: usize,
    layout: &'a str,
) -> impl Iterator<Item = Result<Row<'a>, SeaError>> + 'a {
    text.lines()
        .enumerate()
        .map(|(k, l)| (k + 1, l.split_whitespace().collect::<Vec<_>>()))
        .filter(|(_, toks)| !toks.is_empty())
        .map(move |(line, toks)| {
            need(file, line, &toks, n, layout)?;
            Ok(Row { file, line, toks })
        })
}

fn need(file: &str, line: usize, toks: &[&str], n: usize, layout: &str) -> Result<(), SeaError> {
    if toks.len() < n {
        return Err(SeaError::Parse {
            file: file.to_string(),
            line,
            message: format!("expected {n} columns ({layout}), found {}", toks.len()),
        });
    }
    Ok(())
}

fn mode(file: &str, line: usize, tok: &str) -> Result<usize, SeaError> {
    let i = index(file, line, tok)?;
    if !(1..=6).contains(&i) {
        return Err(SeaError::Parse {
            file: file.to_string(),
            line,
            message: format!("mode index must be 1..6, found {i}"),
        });
    }
    Ok(i as usize)
}

pub fn parse_radiation(file: &str, text: &str) -> Result<Vec<RadiationRow>, SeaError> {
    let out = table(file, text, 4, "PER I J Abar [Bbar]")
        .map(|r| {
            let r = r?;
            Ok(RadiationRow {
                period_s: r.number(0)?,
                i: r.mode(1)?,
                j: r.mode(2)?,
                a_bar: r.number(3)?,
                b_bar: if r.toks.len() >= 5 { r.number(4)? } else { 0.0 },
            })
        })
        .collect::<Result<Vec<_>, SeaError>>()?;
    if out.is_empty() {
        return Err(SeaError::MissingData {
            file: file.to_string(),
            message: "no added-mass rows found".into(),
        });
    }
    Ok(out)
}

pub fn parse_response(file: &str, text: &str) -> Result<Vec<ResponseRow>, SeaError> {
    table(file, text, 7, "PER BETA I |X| phase Re Im")
        .map(|r| {
            let r = r?;
            Ok(ResponseRow {
                period_s: r.number(0)?,
                beta_deg: r.number(1)?,
                i: r.mode(2)?,
                re: r.number(5)?,
                im: r.number(6)?,
            })
        })
        .collect()
}

pub fn parse_hydrostatics(file: &str, text: &str) -> Result<[[f64; 6]; 6], SeaError> {
    let mut c = [[0.0; 6]; 6];
    for r in table(file, text, 3, "I J Cbar") {
        let r = r?;
        c[r.mode(0)? - 1][r.mode(1)? - 1] = r.number(2)?;
    }
    Ok(c)
}

pub fn parse_drift(file: &str, text: &str) -> Result<Vec<DriftRow>, SeaError> {
    let mut out = Vec::new();
    for r in table(file, text, 8, "PER BETA1 BETA2 I |F| phase Re Im") {
        let r = r?;
        if r.index(3)? < 0 {
            continue; // alternative moment evaluation (pressure integration); I = 1..6 are used
        }
        out.push(DriftRow {
            period_s: r.number(0)?,
            beta1_deg: r.number(1)?,
            beta2_deg: r.number(2)?,
            i: r.mode(3)?,
            re: r.number(6)?,
        });
    }
    Ok(out)
}

pub fn parse_frc(file: &str, text: &str) -> Result<FrcData, SeaError> {
    let lines: Vec<(usize, Vec<&str>)> = text
        .lines()
        .enumerate()
        .map(|(n, l)| (n + 1, l.split_whitespace().collect()))
        .collect();
    let end = |what: &str| SeaError::MissingData {
        file: file.to_string(),
        message: format!("file ends before the {what} (expected the IALTFRC = 2 layout)"),
    };
    // line 1 title, line 2 IOPTN flags, line 3 RHO, line 4 XCG YCG ZCG, then 3 optional matrices.
    let mut it = lines.into_iter().skip(2).filter(|(_, t)| !t.is_empty());
    let (ln, t) = it.next().ok_or_else(|| end("density RHO"))?;
    let rho_kg_m3 = number(file, ln, t[0])?;
    let (ln, t) = it.next().ok_or_else(|| end("centre of gravity"))?;
    need(file, ln, &t, 3, "XCG YCG ZCG")?;
    let cg_m = [
        number(file, ln, t[0])?,
        number(file, ln, t[1])?,
        number(file, ln, t[2])?,
    ];
    let mut read_matrix = |what: &str| -> Result<[[f64; 6]; 6], SeaError> {
        let mut m = [[0.0; 6]; 6];
        let (ln, t) = it.next().ok_or_else(|| end(what))?;
        let flag = index(file, ln, t[0])?;
        if flag == 1 {
            for row in m.iter_mut() {
                let (ln, t) = it.next().ok_or_else(|| end(what))?;
                need(file, ln, &t, 6, "six matrix entries")?;
                for (k, v) in row.iter_mut().enumerate() {
                    *v = number(file, ln, t[k])?;
                }
            }
        } else if flag != 0 {
            return Err(SeaError::Parse {
                file: file.to_string(),
                line: ln,
                message: format!(
                    "expected the {what} flag 0 or 1 (IALTFRC = 2 layout), found {flag}"
                ),
            });
        }
        Ok(m)
    };
    let mass = read_matrix("mass matrix")?;
    let external_damping = read_matrix("external damping matrix")?;
    let external_stiffness = read_matrix("external stiffness matrix")?;
    if mass[0][0] <= 0.0 {
        return Err(SeaError::MissingData {
            file: file.to_string(),
            message:
                "mass matrix M(1,1) must be positive (IALTFRC = 2 with the mass flag set to 1)"
                    .into(),
        });
    }
    Ok(FrcData {
        rho_kg_m3,
        cg_m,
        mass,
        external_damping,
        external_stiffness,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_error(e: SeaError) -> (String, usize, String) {
        match e {
            SeaError::Parse {
                file,
                line,
                message,
            } => (file, line, message),
            other => panic!("not a parse error: {other}"),
        }
    }

    #[test]
    fn radiation_rows_take_fortran_exponents_and_an_absent_damping() {
        let text = "\n  -1.000000E+00   1   1   1.234D+00\n  1.0E+01   3 5  2.5E-01  7.5d-02\n";
        let rows = parse_radiation("m.1", text).unwrap();
        assert_eq!(
            rows,
            [
                RadiationRow {
                    period_s: -1.0,
                    i: 1,
                    j: 1,
                    a_bar: 1.234,
                    b_bar: 0.0
                },
                RadiationRow {
                    period_s: 10.0,
                    i: 3,
                    j: 5,
                    a_bar: 0.25,
                    b_bar: 0.075
                },
            ]
        );
        let e = parse_radiation("m.1", "\n\n").unwrap_err();
        assert!(matches!(e, SeaError::MissingData { .. }), "{e}");
    }

    #[test]
    fn drift_rows_skip_the_pressure_integration_modes() {
        let text = "10.0 0.0 0.0 1 2.0 0.0 2.0 0.0\n10.0 0.0 0.0 -5 9.0 0.0 9.0 0.0\n10.0 0.0 0.0 5 3.0 0.0 -3.0 0.0\n";
        let rows = parse_drift("m.9", text).unwrap();
        assert_eq!(
            rows.iter().map(|r| (r.i, r.re)).collect::<Vec<_>>(),
            [(1, 2.0), (5, -3.0)]
        );
    }

    #[test]
    fn a_bad_row_is_named_by_file_line_and_what_was_expected() {
        // line 3 (after a blank line) has 6 of the 7 columns of a .3 file
        let text = "10.0 0.0 1 1.0 0.0 1.0 0.0\n\n10.0 0.0 2 1.0 0.0 1.0\n";
        let (file, line, message) = parse_error(parse_response("m.3", text).unwrap_err());
        assert_eq!((file.as_str(), line), ("m.3", 3));
        assert_eq!(
            message,
            "expected 7 columns (PER BETA I |X| phase Re Im), found 6"
        );

        let (_, line, message) =
            parse_error(parse_hydrostatics("m.hst", "1 1 2.0\n3 7 1.0\n").unwrap_err());
        assert_eq!(
            (line, message.as_str()),
            (2, "mode index must be 1..6, found 7")
        );

        let (_, line, message) = parse_error(parse_radiation("m.1", "10.0 1 1 abc\n").unwrap_err());
        assert_eq!(
            (line, message.as_str()),
            (1, "expected a number, found 'abc'")
        );

        let (_, _, message) = parse_error(parse_hydrostatics("m.hst", "1.5 1 2.0\n").unwrap_err());
        assert!(message.contains("integer mode index"), "{message}");
    }

    #[test]
    fn hydrostatics_fill_the_named_entries() {
        let c = parse_hydrostatics("m.hst", "3 3 1.5\n4 4 2.5\n3 5 -0.5\n").unwrap();
        assert_eq!((c[2][2], c[3][3], c[2][4], c[0][0]), (1.5, 2.5, -0.5, 0.0));
    }
}
