//! Quasi-static elastic catenary of one mooring line with seabed contact and no seabed friction
//! (Jonkman 2007, NREL/TP-500-41958; MoorPy Catenary.py with CB = 0). Given the horizontal and
//! vertical fairlead-anchor spans XF, ZF (m), it solves for the fairlead tension components H, V (N).
use super::SeaError;

/// A homogeneous line. `weight_n_m` is the submerged weight per length w = (m - rho pi D^2/4) g.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LineProperties {
    pub length_m: f64,
    pub weight_n_m: f64,
    pub ea_n: f64,
}

/// Fairlead tension components: H horizontal (toward the anchor), V vertical (downward on the body).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineEnd {
    pub h_n: f64,
    pub v_n: f64,
}

impl LineEnd {
    pub fn tension_n(&self) -> f64 {
        self.h_n.hypot(self.v_n)
    }
}

impl LineProperties {
    /// The spans (XF, ZF) that fairlead forces (H, V) produce: the forward problem.
    pub fn spans_m(&self, h_n: f64, v_n: f64) -> (f64, f64) {
        let (l, w, ea) = (self.length_m, self.weight_n_m, self.ea_n);
        let r = v_n / h_n;
        if v_n < w * l {
            // part of the line (length L - V/w) lies on the seabed, where the tension is H
            let lb = l - v_n / w;
            let x = lb + h_n / w * r.asinh() + h_n * l / ea;
            let z = h_n / w * ((1.0 + r * r).sqrt() - 1.0) + v_n * v_n / (2.0 * ea * w);
            (x, z)
        } else {
            let va = v_n - w * l;
            let ra = va / h_n;
            let x = h_n / w * (r.asinh() - ra.asinh()) + h_n * l / ea;
            let z = h_n / w * ((1.0 + r * r).sqrt() - (1.0 + ra * ra).sqrt())
                + (v_n * l - w * l * l / 2.0) / ea;
            (x, z)
        }
    }

    /// An inextensible seabed-contact estimate used to start Newton: bisection on H.
    fn initial_guess(&self, xf_m: f64, zf_m: f64) -> LineEnd {
        let (l, w) = (self.length_m, self.weight_n_m);
        let x_of = |h: f64| {
            let v = (w * zf_m * (w * zf_m + 2.0 * h)).sqrt();
            let ls = (v / w).min(l);
            (l - ls + h / w * (v / h).asinh(), v)
        };
        let (mut lo, mut hi) = (1.0f64, 1e10f64);
        for _ in 0..200 {
            let mid = (lo * hi).sqrt();
            if x_of(mid).0 < xf_m {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let h = (lo * hi).sqrt();
        LineEnd {
            h_n: h,
            v_n: x_of(h).1.min(1.2 * w * l),
        }
    }
}

/// Solves spans_m(H, V) = (XF, ZF) by damped 2x2 Newton. `guess` (e.g. the last step's solution)
/// speeds it up; without one an inextensible estimate is used.
pub fn solve_catenary(
    line: &LineProperties,
    xf_m: f64,
    zf_m: f64,
    guess: Option<LineEnd>,
) -> Result<LineEnd, SeaError> {
    if !(xf_m > 0.0 && zf_m > 0.0 && xf_m.is_finite() && zf_m.is_finite()) {
        return Err(SeaError::Catenary(format!(
            "fairlead-anchor spans must be positive, got XF = {xf_m} m, ZF = {zf_m} m"
        )));
    }
    let stretched = line.length_m * 1.2;
    if xf_m.hypot(zf_m) >= stretched {
        return Err(SeaError::Catenary(format!(
            "span {:.1} m is beyond 120 % of the line length {:.1} m: the line would break",
            xf_m.hypot(zf_m),
            line.length_m
        )));
    }
    if xf_m <= line.length_m - zf_m {
        // Slack: the line hangs vertically and the rest lies on the seabed (the H -> 0 limit).
        let v = line.weight_n_m * zf_m;
        return Ok(LineEnd { h_n: 0.0, v_n: v });
    }
    let mut s = guess.unwrap_or_else(|| line.initial_guess(xf_m, zf_m));
    let resid = |e: &LineEnd| {
        let (x, z) = line.spans_m(e.h_n, e.v_n);
        (x - xf_m, z - zf_m)
    };
    let mut r = resid(&s);
    for _ in 0..100 {
        let norm = r.0.hypot(r.1);
        if norm < 1e-7 {
            return Ok(s);
        }
        let dh = 1e-6 * s.h_n.max(1.0);
        let dv = 1e-6 * s.v_n.abs().max(1.0);
        let rh = resid(&LineEnd {
            h_n: s.h_n + dh,
            v_n: s.v_n,
        });
        let rv = resid(&LineEnd {
            h_n: s.h_n,
            v_n: s.v_n + dv,
        });
        let (j11, j21) = ((rh.0 - r.0) / dh, (rh.1 - r.1) / dh);
        let (j12, j22) = ((rv.0 - r.0) / dv, (rv.1 - r.1) / dv);
        let det = j11 * j22 - j12 * j21;
        if det.abs() < 1e-300 || !det.is_finite() {
            break;
        }
        let step_h = (j22 * r.0 - j12 * r.1) / det;
        let step_v = (-j21 * r.0 + j11 * r.1) / det;
        let mut lambda = 1.0;
        loop {
            let trial = LineEnd {
                h_n: (s.h_n - lambda * step_h).max(0.1 * s.h_n),
                v_n: (s.v_n - lambda * step_v).max(0.0),
            };
            let rt = resid(&trial);
            if rt.0.hypot(rt.1) < norm || lambda < 1e-4 {
                s = trial;
                r = rt;
                break;
            }
            lambda *= 0.5;
        }
    }
    if r.0.hypot(r.1) < 1e-4 {
        return Ok(s);
    }
    Err(SeaError::Catenary(format!(
        "no convergence for XF = {xf_m:.3} m, ZF = {zf_m:.3} m (residual {:.2e} m)",
        r.0.hypot(r.1)
    )))
}
