//! Figures with plotters, each as SVG and beside it as PNG (for documents and chats that do
//! not show SVG): tracking views of one evaluation and learning curves.

use crate::eval::StepRecord;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

type PlotResult = Result<(), String>;

/// The text face of the figures (DejaVu Sans: assets/fonts/LICENSE): the PNG's glyphs, and the
/// SVG's text sizes for the layout.
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// A figure drawn on any backend.
trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>, path: &Path) -> PlotResult;
}

/// `fig` at `size` pixels as `path` (SVG) and `path` with extension png, each written whole
/// (a run directory refreshes its curve while it trains).
fn write(path: &Path, (w, h): (u32, u32), fig: &impl Figure) -> PlotResult {
    static FONTS: std::sync::Once = std::sync::Once::new();
    // the embedded face always parses (`curves_write_svg_and_png`)
    let font = || plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok();
    FONTS.call_once(|| assert!(font(), "the embedded font parses"));
    let mut svg = String::new();
    fig.draw(SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area(), path)?;
    crate::files::write_atomic(path, svg.as_bytes()).map_err(|e| err(path, e))?;
    let png = path.with_extension("png");
    let mut rgb = vec![255u8; 3 * w as usize * h as usize]; // (h, w, 3)
    fig.draw(BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area(), &png)?;
    let mut bytes = Vec::new();
    let mut enc = png::Encoder::new(&mut bytes, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header().and_then(|mut wr| wr.write_image_data(&rgb)).map_err(|e| err(&png, e))?;
    crate::files::write_atomic(&png, &bytes).map_err(|e| err(&png, e))
}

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
struct Xy<'a> {
    title: &'a str,
    labels: (&'a str, &'a str),
    target: &'a [(f64, f64)],
    tip: &'a [(f64, f64)],
}

impl Figure for Xy<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>, path: &Path) -> PlotResult {
        root.fill(&WHITE).map_err(|e| err(path, e))?;
        let all = self.target.iter().chain(self.tip);
        let ((x0, x1), (y0, y1)) = equal_scales(bounds(all.clone().map(|p| p.0)), bounds(all.map(|p| p.1)));
        let title = format!("{} (equal scales)", self.title);
        let mut chart = ChartBuilder::on(&root)
            .caption(&title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| err(path, e))?;
        chart.configure_mesh().x_desc(self.labels.0).y_desc(self.labels.1).draw().map_err(|e| err(path, e))?;
        chart
            .draw_series(LineSeries::new(self.target.iter().copied(), SAFE[0].stroke_width(2)))
            .map_err(|e| err(path, e))?
            .label("target")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], SAFE[0]));
        chart
            .draw_series(LineSeries::new(self.tip.iter().copied(), SAFE[1]))
            .map_err(|e| err(path, e))?
            .label("tip")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], SAFE[1]));
        chart.configure_series_labels().border_style(BLACK).background_style(WHITE).draw().map_err(|e| err(path, e))?;
        root.present().map_err(|e| err(path, e))
    }
}

/// `{stem}_top.svg`, `{stem}_side.svg` and `{stem}_error.svg` in `dir`, each with its PNG.
pub fn tracking(dir: &Path, stem: &str, rec: &[StepRecord]) -> PlotResult {
    let scored: Vec<&StepRecord> = rec.iter().filter(|r| r.scored).collect();
    let tgt_xy: Vec<(f64, f64)> = scored.iter().map(|r| (r.target_x_m, r.target_y_m)).collect();
    let tip_xy: Vec<(f64, f64)> = scored.iter().map(|r| (r.tip_x_m, r.tip_y_m)).collect();
    let top = format!("{stem}: top view");
    let xy = Xy { title: &top, labels: ("x [m]", "y [m]"), target: &tgt_xy, tip: &tip_xy };
    write(&dir.join(format!("{stem}_top.svg")), (640, 480), &xy)?;
    let reach = |x: f64, y: f64| x.hypot(y);
    let tgt_rz: Vec<(f64, f64)> = scored.iter().map(|r| (reach(r.target_x_m, r.target_y_m), r.target_z_m)).collect();
    let tip_rz: Vec<(f64, f64)> = scored.iter().map(|r| (reach(r.tip_x_m, r.tip_y_m), r.tip_z_m)).collect();
    let side = format!("{stem}: side view");
    let rz = Xy { title: &side, labels: ("reach from swing axis [m]", "z [m]"), target: &tgt_rz, tip: &tip_rz };
    write(&dir.join(format!("{stem}_side.svg")), (640, 480), &rz)?;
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
/// orders of magnitude), as `path` and its PNG.
pub fn curves(path: &Path, title: &str, xl: &str, yl: &str, series: &[Series]) -> PlotResult {
    write(path, (720, 480), &Curves { title, labels: (xl, yl), series })
}

struct Curves<'a> {
    title: &'a str,
    labels: (&'a str, &'a str),
    series: &'a [Series],
}

impl Figure for Curves<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>, path: &Path) -> PlotResult {
        let series = self.series;
        root.fill(&WHITE).map_err(|e| err(path, e))?;
        let pts = || series.iter().flat_map(|s| s.1.iter().copied());
        let band_y = || series.iter().flat_map(|s| s.2.iter().flatten().flat_map(|b| [b.1, b.2]));
        let (x0, x1) = bounds(pts().map(|p| p.0));
        let ys = pts().map(|p| p.1).chain(band_y()).filter(|y| *y > 0.0 && y.is_finite());
        let (lo, hi) = (ys.clone().fold(f64::INFINITY, f64::min), ys.fold(f64::NEG_INFINITY, f64::max));
        let (y0, y1) = if lo <= hi { (lo / 1.2, hi * 1.2) } else { (0.1, 10.0) };
        let mut chart = ChartBuilder::on(&root)
            .caption(self.title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
            .map_err(|e| err(path, e))?;
        chart
            .configure_mesh()
            .x_desc(self.labels.0)
            .y_desc(self.labels.1)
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

    /// A curve is written as SVG and as a PNG of the same size with its text drawn (glyph
    /// pixels other than white and the curves' colours), each whole.
    #[test]
    fn curves_write_svg_and_png() {
        let dir = std::env::temp_dir().join(format!("exrl-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("c.svg");
        let line: Vec<(f64, f64)> = (1..50).map(|i| (i as f64 * 1000.0, 100.0 / i as f64)).collect();
        super::curves(&path, "a title", "step", "rmse [cm]", &[("one", line, None)]).unwrap();
        assert!(std::fs::read_to_string(&path).unwrap().contains("a title"));
        let png = std::fs::read(dir.join("c.png")).unwrap();
        let decoder = png::Decoder::new(std::io::Cursor::new(png));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (720, 480));
        let dark = buf.chunks(3).filter(|p| p.iter().all(|&c| c < 60)).count();
        assert!(dark > 1000, "black text and axes: {dark} dark pixels");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A flat path and a tip 2 cm above it: the z range is widened to the reach's scale.
    #[test]
    fn tracking_views_have_equal_scales() {
        let ((x0, x1), (y0, y1)) = super::equal_scales((4.5, 7.5), (-0.61, -0.59));
        assert!(((x1 - x0) / 570.0 - (y1 - y0) / 400.0).abs() < 1e-12);
        assert!((x0, x1) == (4.5, 7.5) && y1 - y0 > 2.0);
    }
}
