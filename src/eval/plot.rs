//! SVG figures with plotters: tracking views of one evaluation and learning curves.

use crate::eval::StepRecord;
use plotters::prelude::*;
use std::path::Path;

type PlotResult = Result<(), String>;

fn err(path: &Path, e: impl std::fmt::Display) -> String {
    format!("{}: cannot draw: {e}", path.display())
}

/// A padded range of the finite values; (0, 1) when there are none (an axis of infinite
/// extent never ends drawing its ticks).
fn bounds(vals: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let finite = vals.filter(|v| v.is_finite());
    let lo = finite.clone().fold(f64::INFINITY, f64::min);
    let hi = finite.fold(f64::NEG_INFINITY, f64::max);
    if lo > hi {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-3 * (1.0 + lo.abs().max(hi.abs())));
    (lo - pad, hi + pad)
}

/// Axis ranges widened so that a metre spans as many pixels on both axes of the 640 x 480
/// figure's plotting area (about 570 x 400): a 1.6 cm offset is drawn as what it is.
fn equal_scales(x: (f64, f64), y: (f64, f64)) -> ((f64, f64), (f64, f64)) {
    let (w, h) = (570.0, 400.0);
    let per_px = ((x.1 - x.0) / w).max((y.1 - y.0) / h);
    let (cx, cy) = ((x.0 + x.1) / 2.0, (y.0 + y.1) / 2.0);
    ((cx - per_px * w / 2.0, cx + per_px * w / 2.0), (cy - per_px * h / 2.0, cy + per_px * h / 2.0))
}

/// Target vs tip in two coordinates of the scored part (top view: x-y; side view: reach-z).
fn xy_plot(path: &Path, title: &str, xl: &str, yl: &str, target: &[(f64, f64)], tip: &[(f64, f64)]) -> PlotResult {
    let root = SVGBackend::new(path, (640, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let all = target.iter().chain(tip);
    let ((x0, x1), (y0, y1)) = equal_scales(bounds(all.clone().map(|p| p.0)), bounds(all.map(|p| p.1)));
    let title = format!("{title} (equal scales)");
    let mut chart = ChartBuilder::on(&root)
        .caption(&title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| err(path, e))?;
    chart.configure_mesh().x_desc(xl).y_desc(yl).draw().map_err(|e| err(path, e))?;
    chart
        .draw_series(LineSeries::new(target.iter().copied(), SAFE[0].stroke_width(2)))
        .map_err(|e| err(path, e))?
        .label("target")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], SAFE[0]));
    chart
        .draw_series(LineSeries::new(tip.iter().copied(), SAFE[1]))
        .map_err(|e| err(path, e))?
        .label("tip")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], SAFE[1]));
    chart.configure_series_labels().border_style(BLACK).background_style(WHITE).draw().map_err(|e| err(path, e))?;
    root.present().map_err(|e| err(path, e))
}

/// `{stem}_top.svg`, `{stem}_side.svg` and `{stem}_error.svg` in `dir`.
pub fn tracking(dir: &Path, stem: &str, rec: &[StepRecord]) -> PlotResult {
    let scored: Vec<&StepRecord> = rec.iter().filter(|r| r.scored).collect();
    let tgt_xy: Vec<(f64, f64)> = scored.iter().map(|r| (r.target_x_m, r.target_y_m)).collect();
    let tip_xy: Vec<(f64, f64)> = scored.iter().map(|r| (r.tip_x_m, r.tip_y_m)).collect();
    xy_plot(&dir.join(format!("{stem}_top.svg")), &format!("{stem}: top view"), "x [m]", "y [m]", &tgt_xy, &tip_xy)?;
    let reach = |x: f64, y: f64| x.hypot(y);
    let tgt_rz: Vec<(f64, f64)> = scored.iter().map(|r| (reach(r.target_x_m, r.target_y_m), r.target_z_m)).collect();
    let tip_rz: Vec<(f64, f64)> = scored.iter().map(|r| (reach(r.tip_x_m, r.tip_y_m), r.tip_z_m)).collect();
    let side = dir.join(format!("{stem}_side.svg"));
    xy_plot(&side, &format!("{stem}: side view"), "reach from swing axis [m]", "z [m]", &tgt_rz, &tip_rz)?;
    let e: Vec<(f64, f64)> = scored.iter().map(|r| (r.t_s, r.err_m * 100.0)).collect();
    curves(
        &dir.join(format!("{stem}_error.svg")),
        &format!("{stem}: tracking error"),
        "t [s]",
        "error [cm]",
        &[("error", e, None)],
    )
}

/// A series: label, (x, y) mean curve, optional (x, lo, hi) band.
pub type Series = (&'static str, Vec<(f64, f64)>, Option<Vec<(f64, f64, f64)>>);

/// Okabe & Ito's colour-blind-safe palette (blue, vermillion, bluish green, orange).
const SAFE: [RGBColor; 4] = [RGBColor(0, 114, 178), RGBColor(213, 94, 0), RGBColor(0, 158, 115), RGBColor(230, 159, 0)];

/// Steps as ticks: 500000 → "500k".
fn steps_tick(x: &f64) -> String {
    if x.abs() >= 1000.0 { format!("{:.0}k", x / 1000.0) } else { format!("{x:.0}") }
}

/// Line plot of several series with optional min-max bands, on a log y axis (errors fall by
/// orders of magnitude), written atomically (a run directory refreshes it while training).
pub fn curves(path: &Path, title: &str, xl: &str, yl: &str, series: &[Series]) -> PlotResult {
    let mut svg = String::new();
    draw_curves(&mut svg, path, title, xl, yl, series)?;
    crate::files::write_atomic(path, svg.as_bytes()).map_err(|e| err(path, e))
}

fn draw_curves(svg: &mut String, path: &Path, title: &str, xl: &str, yl: &str, series: &[Series]) -> PlotResult {
    let root = SVGBackend::with_string(svg, (720, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let pts = || series.iter().flat_map(|s| s.1.iter().copied());
    let band_y = || series.iter().flat_map(|s| s.2.iter().flatten().flat_map(|b| [b.1, b.2]));
    let (x0, x1) = bounds(pts().map(|p| p.0));
    let ys = pts().map(|p| p.1).chain(band_y()).filter(|y| *y > 0.0 && y.is_finite());
    let (lo, hi) = (ys.clone().fold(f64::INFINITY, f64::min), ys.fold(f64::NEG_INFINITY, f64::max));
    let (y0, y1) = if lo <= hi { (lo / 1.2, hi * 1.2) } else { (0.1, 10.0) };
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
        .map_err(|e| err(path, e))?;
    chart
        .configure_mesh()
        .x_desc(xl)
        .y_desc(yl)
        .x_label_formatter(&steps_tick)
        .y_label_formatter(&|y| format!("{y}"))
        .draw()
        .map_err(|e| err(path, e))?;
    for (i, (label, line, band)) in series.iter().enumerate() {
        let color = SAFE[i % SAFE.len()].to_rgba();
        if let Some(b) = band {
            let poly: Vec<(f64, f64)> =
                b.iter().map(|p| (p.0, p.2)).chain(b.iter().rev().map(|p| (p.0, p.1))).collect();
            chart
                .draw_series(std::iter::once(Polygon::new(poly, color.mix(0.2).filled())))
                .map_err(|e| err(path, e))?;
        }
        chart
            .draw_series(LineSeries::new(line.iter().copied(), color.stroke_width(2)))
            .map_err(|e| err(path, e))?
            .label(*label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
    }
    chart.configure_series_labels().border_style(BLACK).background_style(WHITE).draw().map_err(|e| err(path, e))?;
    root.present().map_err(|e| err(path, e))
}

#[cfg(test)]
mod tests {
    /// No points, or only non-finite ones: a finite range all the same.
    #[test]
    fn ranges_are_finite_without_points() {
        for vals in [vec![], vec![f64::NAN, f64::INFINITY], vec![1e300, 1e300]] {
            let (a, b) = super::bounds(vals.into_iter());
            assert!(a.is_finite() && b.is_finite() && a < b, "{a} {b}");
        }
    }

    /// A flat path and a tip 2 cm above it: the z range is widened to the reach's scale.
    #[test]
    fn tracking_views_have_equal_scales() {
        let ((x0, x1), (y0, y1)) = super::equal_scales((4.5, 7.5), (-0.61, -0.59));
        assert!(((x1 - x0) / 570.0 - (y1 - y0) / 400.0).abs() < 1e-12);
        assert!((x0, x1) == (4.5, 7.5) && y1 - y0 > 2.0);
    }
}
