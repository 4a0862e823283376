//! The paper's spread mooring: 8 chains in 4 groups 90 deg apart, 50 deg between the lines of a group,
//! depth 234 m, 1700 m of 158.76 mm chain (154.53 kg/m, EA 712.7e3 kN, MBL 7200 kN). Each line is either
//! a lumped-mass dynamic line (lumped.rs, the default: line inertia, drag and seabed contact, as the
//! paper's finite-element lines) or a quasi-static elastic catenary (catenary.rs) evaluated from a
//! bilinear table of H, V over the fairlead-anchor spans (validated against the direct solver in tests).
//! Either gives the surge, heave and pitch loads and the top tension of line #1.
//!
//! Layout (x toward the waves' travel, y to port, origin at the SWL centre): groups centred on the
//! diagonals 45/135/225/315 deg through the corner columns at (+-31, +-31) m, lines at group +-25 deg,
//! i.e. azimuths 20, 70, 110, 160, 200, 250, 290, 340 deg. Each fairlead is on the outer face of its
//! corner column (radius 8.8 m) toward its anchor, 10 m below the SWL (1 m above the pontoon deck).
//! Line #1 is the 160 deg line: in head seas the drift pushes the platform to +x, and the upwave
//! lines 160/200 (cos = -0.94) are the most loaded (160 and 200 are equal by symmetry).
//! Numbering continues counter-clockwise: #2 200, #3 250, #4 290, #5 340, #6 20, #7 70, #8 110 deg.
//! The anchors' radius is set by the pretension (default 1000 kN, 14 % of MBL, typical of a chain
//! spread mooring; it gives a surge period of 166 s, in the 100-200 s range of moored semis).
//! The restoring returned is relative to the static equilibrium at x = 0 (the platform is ballasted
//! for the mooring's vertical pull), while the tension is the full fairlead tension.
use super::catenary::{solve_catenary, LineEnd, LineProperties};
use super::lumped::{FairleadLoad, LineScratch, LineSpec, LineState, LumpedLine, LumpedLineConfig};
use super::SeaError;

/// How line loads are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MooringModel {
    /// Lumped-mass lines integrated with the platform (line inertia, drag, seabed contact).
    #[default]
    Dynamic,
    /// Elastic catenaries at the platform's instantaneous position (no line dynamics).
    QuasiStatic,
}

impl MooringModel {
    pub fn name(self) -> &'static str {
        match self {
            MooringModel::Dynamic => "dynamic",
            MooringModel::QuasiStatic => "quasi-static",
        }
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct MooringConfig {
    pub model: MooringModel,
    /// Discretisation and coefficients of the dynamic lines.
    pub dynamic: LumpedLineConfig,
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

impl MooringConfig {
    /// The physical line of this layout in water of density `rho_kg_m3` under gravity `g_m_s2`.
    pub fn line_spec(&self, rho_kg_m3: f64, g_m_s2: f64) -> LineSpec {
        LineSpec {
            length_m: self.line_length_m,
            diameter_m: self.diameter_m,
            mass_kg_m: self.mass_kg_m,
            ea_n: self.ea_n,
            water_depth_m: self.water_depth_m,
            rho_kg_m3,
            g_m_s2,
        }
    }
}

/// The fairlead-anchor spans searched for the pretension's anchor radius: from nearly slack (1 m more
/// than a line hanging straight down) to 1 % stretch (the 1700 m chain at 1000 kN stretches 0.1 %).
fn span_bracket(line: &LineProperties, zf0: f64) -> (f64, f64) {
    (
        line.length_m - zf0 + 1.0,
        (line.length_m * 1.01).min((line.length_m * line.length_m * 1.0201 - zf0 * zf0).sqrt()),
    )
}

impl MooringConfig {
    /// The pretensions (N) this line can hold at rest: the fairlead tension at the shortest and the
    /// longest anchor span searched.
    pub fn pretension_range_n(&self, rho_kg_m3: f64, g_m_s2: f64) -> Result<(f64, f64), SeaError> {
        let area = std::f64::consts::PI * self.diameter_m * self.diameter_m / 4.0;
        let line = LineProperties {
            length_m: self.line_length_m,
            weight_n_m: (self.mass_kg_m - rho_kg_m3 * area) * g_m_s2,
            ea_n: self.ea_n,
        };
        let zf0 = self.water_depth_m - self.fairlead_depth_m;
        let (lo, hi) = span_bracket(&line, zf0);
        let tension_at = |x: f64| solve_catenary(&line, x, zf0, None).map(|e| e.tension_n());
        Ok((tension_at(lo)?, tension_at(hi)?))
    }
}

impl Default for MooringConfig {
    fn default() -> Self {
        MooringConfig {
            model: MooringModel::default(),
            dynamic: LumpedLineConfig::default(),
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
    /// Dynamic model: one lumped line per evaluated line (multiplicity > 0), with its static state at
    /// x = 0, and the resolved line step.
    dynamic: Option<DynamicLines>,
    rho_kg_m3: f64,
    g_m_s2: f64,
}

#[derive(Debug, Clone)]
struct DynamicLines {
    /// (index into `lines`, the line, its static state)
    lines: Vec<(usize, LumpedLine, LineState)>,
    dt_s: f64,
    substeps: usize,
    equilibrium: [f64; 3],
    pretension_line1_n: f64,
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
        let (mut lo, mut hi) = span_bracket(&line, zf0);
        let (t_lo, t_hi) = config.pretension_range_n(rho_kg_m3, g_m_s2)?;
        if t_hi < c.pretension_n || t_lo > c.pretension_n {
            return Err(SeaError::invalid(
                "mooring.pretension_n",
                format!(
                    "pretension {:.0} kN is outside what the line can give ({:.0}-{:.0} kN)",
                    c.pretension_n / 1e3,
                    t_lo / 1e3,
                    t_hi / 1e3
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
            dynamic: None,
            rho_kg_m3,
            g_m_s2,
        };
        sys.equilibrium = sys.absolute_load([0.0; 3], false)?.0;
        Ok(sys)
    }

    /// Builds the dynamic lines for a platform step of `platform_dt_s` and solves their static state at
    /// x = 0 (checks the line step against its stability bound first). Needed before `dynamic_state`.
    pub fn with_dynamic_lines(
        mut self,
        rho_kg_m3: f64,
        g_m_s2: f64,
        platform_dt_s: f64,
    ) -> Result<MooringSystem, SeaError> {
        let c = &self.config;
        let spec = c.line_spec(rho_kg_m3, g_m_s2);
        let mut lines = Vec::new();
        let mut step = None;
        for (i, (l, &mult)) in self.lines.iter().zip(&self.multiplicity).enumerate() {
            if mult == 0.0 {
                continue;
            }
            let lumped = LumpedLine::new(spec, &c.dynamic, l.anchor_m)?;
            let (h, _) = match step {
                Some(s) => s,
                None => {
                    let s = lumped.step_for(&c.dynamic, platform_dt_s)?;
                    step = Some(s);
                    s
                }
            };
            let (state, _) = lumped.relax(l.fairlead_body_m, h)?;
            lines.push((i, lumped, state));
        }
        let (dt_s, substeps) = step.ok_or_else(|| SeaError::invalid("mooring", "no lines"))?;
        let mut dynamic = DynamicLines {
            lines,
            dt_s,
            substeps,
            equilibrium: [0.0; 3],
            pretension_line1_n: 0.0,
        };
        let rest = DynamicMooring::new(&dynamic);
        let (f, t1) = rest.absolute(&self, &dynamic);
        dynamic.equilibrium = f;
        dynamic.pretension_line1_n = t1;
        self.dynamic = Some(dynamic);
        Ok(self)
    }

    /// True when the lines are dynamic (and built).
    pub fn is_dynamic(&self) -> bool {
        self.dynamic.is_some()
    }

    /// The line step (s) and sub-steps per platform step of the dynamic lines.
    pub fn line_step(&self) -> Option<(f64, usize)> {
        self.dynamic.as_ref().map(|d| (d.dt_s, d.substeps))
    }

    /// The lines at rest at x = 0, ready to be integrated with the platform (dynamic model only).
    pub fn dynamic_state(&self) -> Option<DynamicMooring> {
        self.dynamic.as_ref().map(DynamicMooring::new)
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

    /// Pretension of line #1 at x = 0 (N): the dynamic line's static tension when the lines are dynamic.
    pub fn pretension_n(&self) -> Result<f64, SeaError> {
        if let Some(d) = &self.dynamic {
            return Ok(d.pretension_line1_n);
        }
        Ok(self.absolute_load([0.0; 3], true)?.1)
    }
}

/// A path sampled every `dt_s`: cubic Hermite between samples with central-difference rates (one-sided
/// at the ends), so positions, velocities and accelerations are continuous in time.
struct SampledPath<'a> {
    dt_s: f64,
    p: &'a [f64],
}

impl SampledPath<'_> {
    fn rate(&self, k: usize) -> f64 {
        let n = self.p.len();
        match k {
            0 => (self.p[1] - self.p[0]) / self.dt_s,
            k if k == n - 1 => (self.p[n - 1] - self.p[n - 2]) / self.dt_s,
            k => (self.p[k + 1] - self.p[k - 1]) / (2.0 * self.dt_s),
        }
    }

    fn at(&self, t: f64) -> (f64, f64, f64) {
        let n = self.p.len();
        let f = (t / self.dt_s).clamp(0.0, (n - 1) as f64);
        let k = (f.floor() as usize).min(n - 2);
        hermite(
            self.p[k],
            self.rate(k),
            self.p[k + 1],
            self.rate(k + 1),
            self.dt_s,
            f - k as f64,
        )
    }
}

/// Checks a prescribed motion: at least 2 samples per channel, all the same length, all finite.
fn check_motion(dt_s: f64, channels: &[(&str, &[f64])]) -> Result<usize, SeaError> {
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(SeaError::invalid("t", "the time step must be positive"));
    }
    let n = channels[0].1.len();
    for (name, c) in channels {
        if c.len() != n || n < 2 {
            return Err(SeaError::invalid(
                name,
                format!(
                    "need the same number (at least 2) of samples in every column, got {} and {n}",
                    c.len()
                ),
            ));
        }
        if let Some(i) = c.iter().position(|v| !v.is_finite()) {
            return Err(SeaError::invalid(
                name,
                format!("sample {i} is not a finite number"),
            ));
        }
    }
    Ok(n)
}

impl MooringSystem {
    /// Top tension (N) of every line of the layout, sample by sample, for a prescribed platform motion
    /// (surge m, heave m, pitch rad, every `dt_s`): dynamic lines (each started from rest in its x = 0
    /// shape; the motion should start at rest there) or, with `MooringModel::QuasiStatic`, catenaries.
    pub fn tensions_for_platform_motion(
        &self,
        model: MooringModel,
        dt_s: f64,
        surge_m: &[f64],
        heave_m: &[f64],
        pitch_rad: &[f64],
    ) -> Result<Vec<Vec<f64>>, SeaError> {
        let n = check_motion(
            dt_s,
            &[("surge", surge_m), ("heave", heave_m), ("pitch", pitch_rad)],
        )?;
        let paths = [surge_m, heave_m, pitch_rad].map(|p| SampledPath { dt_s, p });
        let platform = |t: f64| {
            let mut x = [0.0; 3];
            let mut v = [0.0; 3];
            let mut a = [0.0; 3];
            for q in 0..3 {
                (x[q], v[q], a[q]) = paths[q].at(t);
            }
            (x, v, a)
        };
        let mut out = Vec::with_capacity(self.lines.len());
        for line in &self.lines {
            let body = line.fairlead_body_m;
            let path = |t: f64| {
                let (x, v, a) = platform(t);
                fairlead_kinematics(body, x, v, a)
            };
            let series = self.tension_along(line, model, n, dt_s, &path)?;
            out.push(series);
        }
        Ok(out)
    }

    /// Top tension (N) of line `index` (0 is line #1) whose fairlead is displaced by (dx, dy, dz) m (earth
    /// axes, from its position at rest) every `dt_s`.
    pub fn tension_for_fairlead_motion(
        &self,
        model: MooringModel,
        index: usize,
        dt_s: f64,
        dx: &[f64],
        dy: &[f64],
        dz: &[f64],
    ) -> Result<Vec<f64>, SeaError> {
        let line = self.lines.get(index).ok_or_else(|| {
            SeaError::invalid(
                "line",
                format!(
                    "the layout has lines 1 to {}, got {}",
                    self.lines.len(),
                    index + 1
                ),
            )
        })?;
        let n = check_motion(dt_s, &[("x", dx), ("y", dy), ("z", dz)])?;
        let paths = [dx, dy, dz].map(|p| SampledPath { dt_s, p });
        let base = line.fairlead_body_m;
        let path = |t: f64| {
            let mut r = base;
            let mut v = [0.0; 3];
            let mut a = [0.0; 3];
            for q in 0..3 {
                let (p, dp, ddp) = paths[q].at(t);
                r[q] += p;
                v[q] = dp;
                a[q] = ddp;
            }
            (r, v, a)
        };
        self.tension_along(line, model, n, dt_s, &path)
    }

    /// Top tension (N) of `line`, `n` samples every `dt_s`, with its fairlead moving along `path`
    /// (position m, velocity m/s and acceleration m/s^2 in earth axes at t s): a catenary at each
    /// position, or the lumped-mass line driven from rest in its x = 0 shape.
    fn tension_along(
        &self,
        line: &MooringLine,
        model: MooringModel,
        n: usize,
        dt_s: f64,
        path: &dyn Fn(f64) -> ([f64; 3], [f64; 3], [f64; 3]),
    ) -> Result<Vec<f64>, SeaError> {
        match model {
            MooringModel::QuasiStatic => (0..n)
                .map(|k| {
                    let (r, _, _) = path(k as f64 * dt_s);
                    self.catenary_tension_n(line, r)
                })
                .collect(),
            MooringModel::Dynamic => {
                let lumped = self.lumped_line(line.anchor_m)?;
                let loads = super::lumped::simulate_prescribed(
                    &lumped,
                    &self.config.dynamic,
                    (n - 1) as f64 * dt_s,
                    dt_s,
                    path,
                )?;
                Ok(loads.iter().map(|l| l.tension_n).collect())
            }
        }
    }

    /// Quasi-static top tension (N) of `line` with its fairlead at `r` (earth axes).
    fn catenary_tension_n(&self, line: &MooringLine, r: [f64; 3]) -> Result<f64, SeaError> {
        let (dx, dy) = (line.anchor_m[0] - r[0], line.anchor_m[1] - r[1]);
        Ok(solve_catenary(&self.line, dx.hypot(dy), r[2] - line.anchor_m[2], None)?.tension_n())
    }

    fn lumped_line(&self, anchor_m: [f64; 3]) -> Result<LumpedLine, SeaError> {
        let c = &self.config;
        LumpedLine::new(
            c.line_spec(self.rho_kg_m3, self.g_m_s2),
            &c.dynamic,
            anchor_m,
        )
    }
}

/// Fairlead position, velocity and acceleration in earth axes of a point `body_m` of the platform at
/// x = [surge, heave, pitch] with rates v and accelerations a (pitch positive bow down, about +y).
fn fairlead_kinematics(
    body_m: [f64; 3],
    x: [f64; 3],
    v: [f64; 3],
    a: [f64; 3],
) -> ([f64; 3], [f64; 3], [f64; 3]) {
    let [xb, yb, zb] = body_m;
    let (s5, c5) = x[2].sin_cos();
    let (rx, rz) = (xb * c5 + zb * s5, -xb * s5 + zb * c5);
    let w2 = v[2] * v[2];
    (
        [x[0] + rx, yb, x[1] + rz],
        [v[0] + rz * v[2], 0.0, v[1] - rx * v[2]],
        [a[0] + rz * a[2] - rx * w2, 0.0, a[1] - rx * a[2] - rz * w2],
    )
}

/// Cubic Hermite interpolation of one DOF over a step of `dt`: value, rate and second derivative at
/// the fraction `s` in [0, 1].
fn hermite(p0: f64, v0: f64, p1: f64, v1: f64, dt: f64, s: f64) -> (f64, f64, f64) {
    let (m0, m1) = (v0 * dt, v1 * dt);
    let (s2, s3) = (s * s, s * s * s);
    let p = (2.0 * s3 - 3.0 * s2 + 1.0) * p0
        + (s3 - 2.0 * s2 + s) * m0
        + (-2.0 * s3 + 3.0 * s2) * p1
        + (s3 - s2) * m1;
    let dp = ((6.0 * s2 - 6.0 * s) * p0
        + (3.0 * s2 - 4.0 * s + 1.0) * m0
        + (-6.0 * s2 + 6.0 * s) * p1
        + (3.0 * s2 - 2.0 * s) * m1)
        / dt;
    let ddp = ((12.0 * s - 6.0) * p0
        + (6.0 * s - 4.0) * m0
        + (-12.0 * s + 6.0) * p1
        + (6.0 * s - 2.0) * m1)
        / (dt * dt);
    (p, dp, ddp)
}

/// The dynamic lines of one simulation: their states move with the platform.
#[derive(Debug, Clone)]
pub struct DynamicMooring {
    states: Vec<LineState>,
    scratch: Vec<LineScratch>,
    /// Platform position at the lines' current time (moment arms).
    x: [f64; 3],
    /// Fairlead loads at the current time.
    loads: Vec<FairleadLoad>,
}

impl DynamicMooring {
    fn new(d: &DynamicLines) -> DynamicMooring {
        let states: Vec<LineState> = d.lines.iter().map(|(_, _, s)| s.clone()).collect();
        let mut scratch = vec![LineScratch::default(); states.len()];
        for ((_, line, _), (st, sc)) in d.lines.iter().zip(states.iter().zip(scratch.iter_mut())) {
            line.prepare(st, sc);
        }
        let loads = d
            .lines
            .iter()
            .zip(states.iter().zip(&scratch))
            .map(|((_, line, _), (st, sc))| line.load(st, sc, [0.0; 3]))
            .collect();
        DynamicMooring {
            states,
            scratch,
            x: [0.0; 3],
            loads,
        }
    }

    /// Total platform load (not relative to equilibrium) and line #1 tension at the current state.
    fn absolute(&self, sys: &MooringSystem, d: &DynamicLines) -> ([f64; 3], f64) {
        let mut f = [0.0; 3];
        let mut t1 = 0.0;
        let (s5, c5) = self.x[2].sin_cos();
        for ((i, _, _), load) in d.lines.iter().zip(&self.loads) {
            let [xb, _, zb] = sys.lines[*i].fairlead_body_m;
            let (rx, rz) = (xb * c5 + zb * s5, -xb * s5 + zb * c5);
            let mult = sys.multiplicity[*i];
            let [fx, _, fz] = load.force_n;
            f[0] += mult * fx;
            f[1] += mult * fz;
            f[2] += mult * (rz * fx - rx * fz);
            if *i == 0 {
                t1 = load.tension_n;
            }
        }
        (f, t1)
    }

    /// Mooring load at the lines' current time, relative to the static equilibrium at x = 0, and the
    /// top tension of line #1.
    pub fn load(&self, sys: &MooringSystem) -> MooringLoad {
        let d = sys
            .dynamic
            .as_ref()
            .expect("a DynamicMooring comes from a system with dynamic lines");
        let (f, t1) = self.absolute(sys, d);
        MooringLoad {
            force: [
                f[0] - d.equilibrium[0],
                f[1] - d.equilibrium[1],
                f[2] - d.equilibrium[2],
            ],
            tension_line1_n: t1,
        }
    }

    /// Advances the lines over one platform step of `dt` s, the platform moving from (x0, v0) to
    /// (x1, v1) along a cubic Hermite path (the fairleads follow it at every line sub-step).
    pub fn advance(
        &mut self,
        sys: &MooringSystem,
        x0: [f64; 3],
        v0: [f64; 3],
        x1: [f64; 3],
        v1: [f64; 3],
        dt: f64,
    ) {
        let d = sys
            .dynamic
            .as_ref()
            .expect("a DynamicMooring comes from a system with dynamic lines");
        let k = d.substeps;
        let path = |s: f64| {
            let mut x = [0.0; 3];
            let mut v = [0.0; 3];
            let mut a = [0.0; 3];
            for q in 0..3 {
                (x[q], v[q], a[q]) = hermite(x0[q], v0[q], x1[q], v1[q], dt, s);
            }
            (x, v, a)
        };
        for (((i, line, _), state), scratch) in d
            .lines
            .iter()
            .zip(self.states.iter_mut())
            .zip(self.scratch.iter_mut())
        {
            let body = sys.lines[*i].fairlead_body_m;
            for j in 1..=k {
                let (x, v, a) = path(j as f64 / k as f64);
                let (r, rv, _) = fairlead_kinematics(body, x, v, a);
                line.step(state, scratch, d.dt_s, r, rv);
            }
        }
        let (x, v, a) = path(1.0);
        self.x = x;
        for (((i, line, _), state), (scratch, load)) in d
            .lines
            .iter()
            .zip(&self.states)
            .zip(self.scratch.iter().zip(self.loads.iter_mut()))
        {
            let (_, _, ra) = fairlead_kinematics(sys.lines[*i].fairlead_body_m, x, v, a);
            *load = line.load(state, scratch, ra);
        }
    }
}
