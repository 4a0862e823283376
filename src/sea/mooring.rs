//! The paper's spread mooring: 8 chains in 4 groups 90 deg apart, 50 deg between the lines of a group,
//! depth 234 m, 1700 m of 158.76 mm chain (154.53 kg/m, EA 712.7e3 kN, MBL 7200 kN), each a
//! quasi-static elastic catenary (catenary.rs) evaluated from a bilinear table of H, V over the
//! fairlead-anchor spans (validated against the direct solver in tests), giving the surge, heave and
//! pitch restoring and the top tension of line #1.
//!
//! Layout (x toward the waves' travel, y to port, origin at the SWL centre): groups centred on the
//! diagonals 45/135/225/315 deg through the corner columns at (+-31, +-31) m, lines at group +-25 deg,
//! i.e. azimuths 20, 70, 110, 160, 200, 250, 290, 340 deg. Each fairlead is on the outer face of its
//! corner column (radius 8.8 m) toward its anchor, 10 m below the SWL (1 m above the pontoon deck).
//! Line #1 is the 160 deg line: in head seas the drift pushes the platform to +x, and the upwave
//! lines 160/200 (cos = -0.94) are the most loaded (160 and 200 are equal by symmetry).
//! Numbering continues counter-clockwise: #2 200, #3 250, #4 290, #5 340, #6 20, #7 70, #8 110 deg.
//! The anchors' radius is set by the pretension (default 1000 kN, 14 % of MBL, typical of a chain
//! spread mooring; it gives a surge period near 150 s, in the 100-200 s range of moored semis).
//! The restoring returned is relative to the static equilibrium at x = 0 (the platform is ballasted
//! for the mooring's vertical pull), while the tension is the full fairlead tension.
use super::catenary::{solve_catenary, LineEnd, LineProperties};
use super::SeaError;

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct MooringConfig {
    pub water_depth_m: f64,
    pub line_length_m: f64,
    /// OrcaFlex equivalent (hydrodynamic) diameter of studless chain, 1.8 d; sets the buoyancy.
    pub diameter_m: f64,
    pub mass_kg_m: f64,
    pub ea_n: f64,
    pub mbl_n: f64,
    pub group_azimuths_deg: Vec<f64>,
    pub group_spread_deg: f64,
    pub column_centre_m: f64,
    pub column_radius_m: f64,
    pub fairlead_depth_m: f64,
    pub pretension_n: f64,
}

impl Default for MooringConfig {
    fn default() -> Self {
        MooringConfig {
            water_depth_m: 234.0,
            line_length_m: 1700.0,
            diameter_m: 0.15876,
            mass_kg_m: 154.53,
            ea_n: 712.7e6,
            mbl_n: 7200e3,
            group_azimuths_deg: vec![135.0, 225.0, 315.0, 45.0],
            group_spread_deg: 50.0,
            column_centre_m: 31.0,
            column_radius_m: 8.8,
            fairlead_depth_m: 10.0,
            pretension_n: 1000e3,
        }
    }
}

/// One line: fairlead in body coordinates, anchor in earth coordinates (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MooringLine {
    pub azimuth_deg: f64,
    pub fairlead_body_m: [f64; 3],
    pub anchor_m: [f64; 3],
}

/// Bilinear table of (H, V) over XF in [x0, x0 + (nx-1) dx] and ZF in [z0, z0 + (nz-1) dz].
#[derive(Debug, Clone)]
struct CatenaryTable {
    x0: f64,
    dx: f64,
    nx: usize,
    z0: f64,
    dz: f64,
    nz: usize,
    hv: Vec<(f64, f64)>,
}

impl CatenaryTable {
    fn lookup(&self, xf: f64, zf: f64) -> Option<LineEnd> {
        let fx = (xf - self.x0) / self.dx;
        let fz = (zf - self.z0) / self.dz;
        if !(fx >= 0.0 && fz >= 0.0) {
            return None;
        }
        let (ix, iz) = (fx as usize, fz as usize);
        if ix + 1 >= self.nx || iz + 1 >= self.nz {
            return None;
        }
        let (tx, tz) = (fx - ix as f64, fz - iz as f64);
        let at = |i: usize, j: usize| self.hv[i * self.nz + j];
        let (a, b, c, d) = (
            at(ix, iz),
            at(ix + 1, iz),
            at(ix, iz + 1),
            at(ix + 1, iz + 1),
        );
        let mix = |p: f64, q: f64, r: f64, s: f64| {
            (p * (1.0 - tx) + q * tx) * (1.0 - tz) + (r * (1.0 - tx) + s * tx) * tz
        };
        Some(LineEnd {
            h_n: mix(a.0, b.0, c.0, d.0),
            v_n: mix(a.1, b.1, c.1, d.1),
        })
    }
}

#[derive(Debug, Clone)]
pub struct MooringSystem {
    pub config: MooringConfig,
    pub line: LineProperties,
    pub lines: Vec<MooringLine>,
    /// Multiplicity of each line in the load sum: a line whose mirror image in the x-z plane is also
    /// in the system counts twice and its mirror zero times, which is exact for surge-heave-pitch
    /// motion (the mirror pair has the same spans; their sway forces cancel). Halves the cost.
    multiplicity: Vec<f64>,
    /// Fairlead-anchor horizontal span at x = 0 (m).
    pub span0_m: f64,
    equilibrium: [f64; 3],
    table: CatenaryTable,
}

/// Mooring loads on the platform at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MooringLoad {
    /// [surge N, heave N, pitch N m] about the body origin, relative to the x = 0 equilibrium.
    pub force: [f64; 3],
    /// Fairlead tension of line #1 (N).
    pub tension_line1_n: f64,
}

impl MooringSystem {
    pub fn new(
        config: MooringConfig,
        rho_kg_m3: f64,
        g_m_s2: f64,
    ) -> Result<MooringSystem, SeaError> {
        let c = &config;
        if !(c.water_depth_m > c.fairlead_depth_m && c.line_length_m > c.water_depth_m) {
            return Err(SeaError::invalid(
                "mooring",
                format!(
                    "need depth > fairlead depth and line length > depth, got depth {} m, fairlead {} m, length {} m",
                    c.water_depth_m, c.fairlead_depth_m, c.line_length_m
                ),
            ));
        }
        let area = std::f64::consts::PI * c.diameter_m * c.diameter_m / 4.0;
        let line = LineProperties {
            length_m: c.line_length_m,
            weight_n_m: (c.mass_kg_m - rho_kg_m3 * area) * g_m_s2,
            ea_n: c.ea_n,
        };
        if line.weight_n_m <= 0.0 {
            return Err(SeaError::invalid(
                "mooring.mass_kg_m",
                "the line must be heavier than water",
            ));
        }
        let zf0 = c.water_depth_m - c.fairlead_depth_m;
        // Anchor span for the requested pretension: tension grows monotonically with the span.
        let tension_at = |x: f64| solve_catenary(&line, x, zf0, None).map(|e| e.tension_n());
        let (mut lo, mut hi) = (
            line.length_m - zf0 + 1.0,
            (line.length_m * 1.01).min((line.length_m * line.length_m * 1.0201 - zf0 * zf0).sqrt()),
        );
        if tension_at(hi)? < c.pretension_n || tension_at(lo)? > c.pretension_n {
            return Err(SeaError::invalid(
                "mooring.pretension_n",
                format!(
                    "pretension {:.0} kN is outside what the line can give ({:.0}-{:.0} kN)",
                    c.pretension_n / 1e3,
                    tension_at(lo)? / 1e3,
                    tension_at(hi)? / 1e3
                ),
            ));
        }
        for _ in 0..80 {
            let mid = 0.5 * (lo + hi);
            if tension_at(mid)? < c.pretension_n {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let span0_m = 0.5 * (lo + hi);
        let mut lines = Vec::new();
        // #1 at group 135 + 25 = 160 deg, then counter-clockwise.
        let mut az: Vec<f64> = c
            .group_azimuths_deg
            .iter()
            .flat_map(|g| [g - c.group_spread_deg / 2.0, g + c.group_spread_deg / 2.0])
            .map(|a| a.rem_euclid(360.0))
            .collect();
        az.sort_by(|a, b| a.total_cmp(b));
        let first = az
            .iter()
            .position(|a| (a - 160.0).abs() < 1e-9)
            .unwrap_or(0);
        az.rotate_left(first);
        for a in az {
            let (s, co) = a.to_radians().sin_cos();
            let col = [
                c.column_centre_m * co.signum(),
                c.column_centre_m * s.signum(),
            ];
            let fair = [
                col[0] + c.column_radius_m * co,
                col[1] + c.column_radius_m * s,
                -c.fairlead_depth_m,
            ];
            let anchor = [
                fair[0] + span0_m * co,
                fair[1] + span0_m * s,
                -c.water_depth_m,
            ];
            lines.push(MooringLine {
                azimuth_deg: a,
                fairlead_body_m: fair,
                anchor_m: anchor,
            });
        }
        // Table: +-100 m of horizontal span, +-25 m of vertical span around the equilibrium.
        let (dx, dz) = (0.5, 1.0);
        let (x0, z0) = (span0_m - 100.0, zf0 - 25.0);
        let (nx, nz) = (401, 51);
        let mut hv = vec![(0.0, 0.0); nx * nz];
        for j in 0..nz {
            let mut guess = None;
            for i in 0..nx {
                let e = solve_catenary(&line, x0 + i as f64 * dx, z0 + j as f64 * dz, guess)?;
                hv[i * nz + j] = (e.h_n, e.v_n);
                guess = Some(e);
            }
        }
        let table = CatenaryTable {
            x0,
            dx,
            nx,
            z0,
            dz,
            nz,
            hv,
        };
        let mirror_of = |a: &MooringLine, b: &MooringLine| {
            let close = |p: f64, q: f64| (p - q).abs() < 1e-6;
            close(a.fairlead_body_m[0], b.fairlead_body_m[0])
                && close(a.fairlead_body_m[1], -b.fairlead_body_m[1])
                && close(a.fairlead_body_m[2], b.fairlead_body_m[2])
                && close(a.anchor_m[0], b.anchor_m[0])
                && close(a.anchor_m[1], -b.anchor_m[1])
                && close(a.anchor_m[2], b.anchor_m[2])
        };
        let multiplicity = (0..lines.len())
            .map(|i| {
                let mirror = (0..lines.len()).find(|&j| j != i && mirror_of(&lines[i], &lines[j]));
                match mirror {
                    // line #1 (index 0) is always evaluated, so its mirror is the one skipped
                    Some(j) if j == 0 || (i != 0 && lines[i].fairlead_body_m[1] < 0.0) => 0.0,
                    Some(_) => 2.0,
                    None => 1.0,
                }
            })
            .collect();
        let mut sys = MooringSystem {
            config,
            line,
            lines,
            multiplicity,
            span0_m,
            equilibrium: [0.0; 3],
            table,
        };
        sys.equilibrium = sys.absolute_load([0.0; 3], false)?.0;
        Ok(sys)
    }

    /// Total mooring load (not relative to equilibrium) and line #1 tension, table or direct solve.
    fn absolute_load(&self, x: [f64; 3], direct: bool) -> Result<([f64; 3], f64), SeaError> {
        let (s5, c5) = x[2].sin_cos();
        let mut f = [0.0; 3];
        let mut t1 = 0.0;
        for (n, (l, &mult)) in self.lines.iter().zip(&self.multiplicity).enumerate() {
            if mult == 0.0 {
                continue;
            }
            let [xb, yb, zb] = l.fairlead_body_m;
            // lever arm from the body origin after the pitch rotation
            let (rx, rz) = (xb * c5 + zb * s5, -xb * s5 + zb * c5);
            let (dx, dy) = (l.anchor_m[0] - (x[0] + rx), l.anchor_m[1] - yb);
            let xf = (dx * dx + dy * dy).sqrt();
            let zf = x[1] + rz - l.anchor_m[2];
            let end = match (direct, self.table.lookup(xf, zf)) {
                (false, Some(e)) => e,
                _ => solve_catenary(&self.line, xf, zf, None)?,
            };
            let fx = end.h_n * dx / xf;
            let fz = -end.v_n;
            f[0] += mult * fx;
            f[1] += mult * fz;
            f[2] += mult * (rz * fx - rx * fz);
            if n == 0 {
                t1 = (end.h_n * end.h_n + end.v_n * end.v_n).sqrt();
            }
        }
        Ok((f, t1))
    }

    /// Mooring load at platform displacement x = [surge m, heave m, pitch rad].
    pub fn load(&self, x: [f64; 3]) -> Result<MooringLoad, SeaError> {
        self.load_with(x, false)
    }

    /// Same as `load`, solving every catenary directly instead of using the table.
    pub fn load_direct(&self, x: [f64; 3]) -> Result<MooringLoad, SeaError> {
        self.load_with(x, true)
    }

    fn load_with(&self, x: [f64; 3], direct: bool) -> Result<MooringLoad, SeaError> {
        let (f, t1) = self.absolute_load(x, direct)?;
        Ok(MooringLoad {
            force: [
                f[0] - self.equilibrium[0],
                f[1] - self.equilibrium[1],
                f[2] - self.equilibrium[2],
            ],
            tension_line1_n: t1,
        })
    }

    /// Pretension of line #1 at x = 0 (N).
    pub fn pretension_n(&self) -> Result<f64, SeaError> {
        Ok(self.absolute_load([0.0; 3], true)?.1)
    }
}
