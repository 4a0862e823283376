//! Figures as SVG, written without a plotting runtime: stacked panels of line series with nice axis
//! ticks, optional log-scale y and a legend. Used by `seakeep plot` (loss curves, prediction against
//! truth) and by the paper study's report (`seakeep bench paper`). Non-finite points break a line.

use std::fmt::Write;

/// Tableau 10, the default palette of matplotlib >= 2.0, so the figures read like the paper's.
pub const PALETTE: [&str; 10] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];

#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub name: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// CSS colour; `None` takes the palette colour of the series' position.
    pub color: Option<String>,
    pub dashed: bool,
}

impl Series {
    pub fn new(name: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Series {
        Series {
            name: name.into(),
            x,
            y,
            color: None,
            dashed: false,
        }
    }

    pub fn color(mut self, c: &str) -> Series {
        self.color = Some(c.to_string());
        self
    }

    pub fn dashed(mut self) -> Series {
        self.dashed = true;
        self
    }
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Log-scale y (non-positive values are dropped).
    pub log_y: bool,
}

const MARGIN_LEFT: f64 = 72.0;
const MARGIN_RIGHT: f64 = 150.0;
const MARGIN_TOP: f64 = 28.0;
const MARGIN_BOTTOM: f64 = 44.0;

/// Panels stacked vertically in one SVG document `width` wide, each `panel_height` tall.
pub fn svg(panels: &[Panel], width: f64, panel_height: f64) -> String {
    let height = panel_height * panels.len().max(1) as f64;
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="Helvetica, Arial, sans-serif" font-size="12">"#
    );
    let _ = writeln!(
        out,
        r#"<rect width="{width}" height="{height}" fill="white"/>"#
    );
    for (i, panel) in panels.iter().enumerate() {
        draw_panel(
            &mut out,
            panel,
            i,
            i as f64 * panel_height,
            width,
            panel_height,
        );
    }
    out.push_str("</svg>\n");
    out
}

/// Data bounds over every finite (and, for log axes, positive) point.
fn bounds(panel: &Panel) -> Option<((f64, f64), (f64, f64))> {
    let mut xs = (f64::INFINITY, f64::NEG_INFINITY);
    let mut ys = (f64::INFINITY, f64::NEG_INFINITY);
    for s in &panel.series {
        for (&x, &y) in s.x.iter().zip(&s.y) {
            if x.is_finite() && y.is_finite() && (!panel.log_y || y > 0.0) {
                let y = if panel.log_y { y.log10() } else { y };
                xs = (xs.0.min(x), xs.1.max(x));
                ys = (ys.0.min(y), ys.1.max(y));
            }
        }
    }
    (xs.0 <= xs.1).then_some((widen(xs), widen(ys)))
}

/// A degenerate range gets some width so the scale is defined.
fn widen((lo, hi): (f64, f64)) -> (f64, f64) {
    if hi > lo {
        (lo, hi)
    } else {
        let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        (lo - d, hi + d)
    }
}

/// Ticks at 1, 2 or 5 times a power of ten, about `target` of them (up to 1.5 times as many), inside [lo, hi].
pub fn nice_ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    let raw = (hi - lo) / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s * 1.5 >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

fn label(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e4 || v.abs() < 1e-3 {
        format!("{v:.0e}")
    } else {
        let s = format!("{v:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

pub fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn draw_panel(out: &mut String, panel: &Panel, index: usize, top: f64, width: f64, height: f64) {
    let (x0, x1) = (MARGIN_LEFT, width - MARGIN_RIGHT);
    let (y0, y1) = (top + MARGIN_TOP, top + height - MARGIN_BOTTOM);
    let _ = writeln!(
        out,
        r#"<text x="{x0}" y="{}" font-weight="bold">{}</text>"#,
        top + 18.0,
        escape(&panel.title)
    );
    let Some(((xl, xh), (yl, yh))) = bounds(panel) else {
        let _ = writeln!(
            out,
            r#"<text x="{x0}" y="{}">no data</text>"#,
            (y0 + y1) / 2.0
        );
        return;
    };
    // Linear y gets 5 % headroom; log y is padded to whole ticks below.
    let (yl, yh) = if panel.log_y {
        (yl.floor(), yh.ceil().max(yl.floor() + 1.0))
    } else {
        let pad = (yh - yl) * 0.05;
        (yl - pad, yh + pad)
    };
    let sx = |x: f64| x0 + (x - xl) / (xh - xl) * (x1 - x0);
    let sy = |y: f64| y1 - (y - yl) / (yh - yl) * (y1 - y0);
    let clip = format!("clip{index}");
    let _ = writeln!(
        out,
        r#"<clipPath id="{clip}"><rect x="{x0}" y="{y0}" width="{}" height="{}"/></clipPath>"#,
        x1 - x0,
        y1 - y0
    );
    // grid and ticks
    let yticks: Vec<(f64, String)> = if panel.log_y {
        (yl as i64..=yh as i64)
            .map(|k| (k as f64, format!("1e{k}")))
            .collect()
    } else {
        nice_ticks(yl, yh, 5)
            .into_iter()
            .map(|v| (v, label(v)))
            .collect()
    };
    for (v, text) in &yticks {
        let y = sy(*v);
        let _ = writeln!(
            out,
            r##"<line x1="{x0}" y1="{y:.1}" x2="{x1}" y2="{y:.1}" stroke="#e5e5e5"/><text x="{}" y="{:.1}" text-anchor="end">{text}</text>"##,
            x0 - 6.0,
            y + 4.0
        );
    }
    for v in nice_ticks(xl, xh, 8) {
        let x = sx(v);
        let _ = writeln!(
            out,
            r##"<line x1="{x:.1}" y1="{y0}" x2="{x:.1}" y2="{y1}" stroke="#e5e5e5"/><text x="{x:.1}" y="{}" text-anchor="middle">{}</text>"##,
            y1 + 16.0,
            label(v)
        );
    }
    let _ = writeln!(
        out,
        r##"<rect x="{x0}" y="{y0}" width="{}" height="{}" fill="none" stroke="#333"/>"##,
        x1 - x0,
        y1 - y0
    );
    let _ = writeln!(
        out,
        r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
        (x0 + x1) / 2.0,
        y1 + 34.0,
        escape(&panel.x_label)
    );
    let _ = writeln!(
        out,
        r#"<text transform="translate({},{}) rotate(-90)" text-anchor="middle">{}</text>"#,
        16.0,
        (y0 + y1) / 2.0,
        escape(&panel.y_label)
    );
    // series: one polyline per unbroken run of points
    for (k, s) in panel.series.iter().enumerate() {
        let color = s
            .color
            .clone()
            .unwrap_or_else(|| PALETTE[k % PALETTE.len()].to_string());
        let dash = if s.dashed {
            r#" stroke-dasharray="5 3""#
        } else {
            ""
        };
        let mut runs: Vec<String> = vec![String::new()];
        for (&x, &y) in s.x.iter().zip(&s.y) {
            let ok = x.is_finite() && y.is_finite() && (!panel.log_y || y > 0.0);
            if !ok {
                if !runs.last().unwrap().is_empty() {
                    runs.push(String::new());
                }
                continue;
            }
            let y = if panel.log_y { y.log10() } else { y };
            let _ = write!(runs.last_mut().unwrap(), "{:.1},{:.1} ", sx(x), sy(y));
        }
        for pts in runs.iter().filter(|p| !p.is_empty()) {
            // A lone point draws no line: mark it.
            if let Some((cx, cy)) = pts
                .trim_end()
                .split_once(',')
                .filter(|_| !pts.trim_end().contains(' '))
            {
                let _ = writeln!(
                    out,
                    r#"<circle clip-path="url(#{clip})" cx="{cx}" cy="{cy}" r="3" fill="{color}"/>"#
                );
            }
            let _ = writeln!(
                out,
                r#"<polyline clip-path="url(#{clip})" fill="none" stroke="{color}" stroke-width="1.3"{dash} points="{}"/>"#,
                pts.trim_end()
            );
        }
        let ly = y0 + 8.0 + 16.0 * k as f64;
        let _ = writeln!(
            out,
            r#"<line x1="{}" y1="{ly}" x2="{}" y2="{ly}" stroke="{color}" stroke-width="2"{dash}/><text x="{}" y="{}">{}</text>"#,
            x1 + 10.0,
            x1 + 30.0,
            x1 + 36.0,
            ly + 4.0,
            escape(&s.name)
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(
            nice_ticks(0.0, 10.0, 5),
            vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]
        );
        assert_eq!(
            nice_ticks(0.0, 200.0, 4),
            vec![0.0, 50.0, 100.0, 150.0, 200.0]
        );
        let t = nice_ticks(-0.37, 0.81, 5);
        assert!(t.first().unwrap() >= &-0.37 && t.last().unwrap() <= &0.81);
        assert!(t.windows(2).all(|w| ((w[1] - w[0]) - 0.2).abs() < 1e-12));
        assert_eq!(t.len(), 6, "{t:?}");
    }

    #[test]
    fn points_land_where_the_scale_puts_them() {
        let panel = Panel {
            title: "a <b> & c".into(),
            x_label: "t (s)".into(),
            y_label: "heave (m)".into(),
            series: vec![
                Series::new("truth", vec![0.0, 1.0, 2.0], vec![0.0, 1.0, 0.0]),
                Series::new("fno", vec![0.0, 1.0, 2.0], vec![0.0, f64::NAN, 0.0]),
            ],
            log_y: false,
        };
        let s = svg(&[panel], 600.0, 300.0);
        assert!(s.contains("a &lt;b&gt; &amp; c"));
        // x 0 -> left edge; y 0 -> 5 % above the bottom of the plot area (headroom).
        let (x0, x1) = (MARGIN_LEFT, 600.0 - MARGIN_RIGHT);
        let (y0, y1) = (MARGIN_TOP, 300.0 - MARGIN_BOTTOM);
        let ybase = y1 - (0.05 / 1.1) * (y1 - y0);
        let expect = format!(
            "{x0:.1},{ybase:.1} {:.1},{:.1}",
            (x0 + x1) / 2.0,
            y0 + (0.05 / 1.1) * (y1 - y0)
        );
        assert!(s.contains(&expect), "{expect} not in\n{s}");
        // the NaN breaks the second series into two single-point runs, each marked
        assert_eq!(s.matches("<polyline").count(), 3);
        assert_eq!(s.matches("<circle").count(), 2);
    }

    #[test]
    fn log_axes_drop_non_positive_values() {
        let panel = Panel {
            series: vec![Series::new(
                "loss",
                vec![1.0, 2.0, 3.0],
                vec![1.0, 0.0, 0.01],
            )],
            log_y: true,
            ..Default::default()
        };
        let s = svg(&[panel], 500.0, 250.0);
        assert!(s.contains(">1e-2<") && s.contains(">1e0<"));
        assert_eq!(s.matches("<polyline").count(), 2);
    }
}
