//! PNG line charts for reports (titles, axes with units, legends), drawn with
//! `plotters` and the DejaVu Sans font embedded in the binary, so that plots render on
//! machines without system fonts.

use pkm_core::error::{Error, Result};
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

const FONT: &str = "sans-serif";

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineStyle {
    /// Solid line.
    Solid,
    /// Dashed line.
    Dashed,
    /// Markers only (e.g. a reference solution at sample points).
    Markers,
    /// Solid line with markers.
    LineMarkers,
}

/// One curve of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend entry.
    pub name: String,
    /// (x, y) points; non-finite points are skipped.
    pub points: Vec<(f64, f64)>,
    /// Drawing style.
    pub style: LineStyle,
}

impl Series {
    /// A series from points.
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>, style: LineStyle) -> Self {
        Series {
            name: name.into(),
            points,
            style,
        }
    }
}

/// One chart panel.
#[derive(Debug, Clone)]
pub struct Chart {
    /// Panel title.
    pub title: String,
    /// x-axis label with unit.
    pub x_label: String,
    /// y-axis label with unit.
    pub y_label: String,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Curves.
    pub series: Vec<Series>,
}

impl Chart {
    /// An empty chart.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Chart {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            log_x: false,
            series: Vec::new(),
        }
    }

    /// With a logarithmic x axis.
    pub fn log_x(mut self) -> Self {
        self.log_x = true;
        self
    }

    /// Adds a series.
    pub fn with(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }

    fn finite_points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.series
            .iter()
            .flat_map(|s| s.points.iter().copied())
            .filter(|(x, y)| x.is_finite() && y.is_finite() && (!self.log_x || *x > 0.0))
    }
}

/// Colours of successive series (colour-blind friendly, Okabe–Ito order).
const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
    RGBColor(240, 228, 66),
];

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is a valid TrueType file; failure here is a build defect.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

fn plot_error(e: impl std::fmt::Display) -> Error {
    Error::Io(format!("plot: {e}"))
}

/// Writes a figure of `panels` arranged in `cols` columns to a PNG file, each panel
/// `panel_size` pixels.
pub fn write_png(path: &Path, panels: &[Chart], cols: usize, panel_size: (u32, u32)) -> Result<()> {
    register_font();
    if panels.is_empty() {
        return Err(Error::Io("plot: no panels".into()));
    }
    let cols = cols.clamp(1, panels.len());
    let rows = panels.len().div_ceil(cols);
    let size = (panel_size.0 * cols as u32, panel_size.1 * rows as u32);
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(plot_error)?;
    let areas = root.split_evenly((rows, cols));
    for (chart, area) in panels.iter().zip(areas.iter()) {
        draw_chart(chart, area)?;
    }
    root.present().map_err(plot_error)?;
    Ok(())
}

fn draw_chart(
    chart: &Chart,
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
) -> Result<()> {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in chart.finite_points() {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (1.0, 10.0, 0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + x0.abs().max(1.0) * 1e-3;
    }
    let pad = (y1 - y0)
        .abs()
        .max(y1.abs().max(y0.abs()) * 1e-6)
        .max(1e-300)
        * 0.06;
    let (y0, y1) = (y0 - pad, y1 + pad);
    if chart.log_x {
        draw_in(chart, area, (x0..x1).log_scale(), y0..y1)
    } else {
        draw_in(chart, area, x0..x1, y0..y1)
    }
}

fn draw_in<X>(
    chart: &Chart,
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    x_range: X,
    y_range: std::ops::Range<f64>,
) -> Result<()>
where
    X: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
{
    let span = (y_range.end - y_range.start).abs();
    let mut ctx = ChartBuilder::on(area)
        .caption(&chart.title, (FONT, 22))
        .margin(14)
        .x_label_area_size(48)
        .y_label_area_size(78)
        .build_cartesian_2d(x_range, y_range)
        .map_err(plot_error)?;
    ctx.configure_mesh()
        .x_desc(&chart.x_label)
        .y_desc(&chart.y_label)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .y_label_formatter(&|v| format_tick(*v, span))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(plot_error)?;
    for (i, s) in chart.series.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite() && (!chart.log_x || *x > 0.0))
            .collect();
        let style = ShapeStyle {
            color: color.to_rgba(),
            filled: false,
            stroke_width: 2,
        };
        let legend_style = style;
        let anno = match s.style {
            LineStyle::Solid => ctx
                .draw_series(LineSeries::new(pts, style))
                .map_err(plot_error)?,
            LineStyle::Dashed => ctx
                .draw_series(DashedLineSeries::new(pts, 8, 5, style))
                .map_err(plot_error)?,
            LineStyle::Markers => ctx
                .draw_series(pts.iter().map(|&p| Circle::new(p, 4, style)))
                .map_err(plot_error)?,
            LineStyle::LineMarkers => {
                ctx.draw_series(pts.iter().map(|&p| Circle::new(p, 3, style.filled())))
                    .map_err(plot_error)?;
                ctx.draw_series(LineSeries::new(pts, style))
                    .map_err(plot_error)?
            }
        };
        if matches!(s.style, LineStyle::Markers) {
            anno.label(&s.name)
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, legend_style));
        } else {
            anno.label(&s.name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], legend_style));
        }
    }
    ctx.configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font((FONT, 14))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(plot_error)?;
    Ok(())
}

/// Tick labels with a sensible number of digits for any magnitude; a tick within 1e-9 of
/// the axis span from zero is zero (round-off of the tick positions).
fn format_tick(v: f64, span: f64) -> String {
    let a = v.abs();
    if a <= 1e-9 * span {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.2e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_a_png_with_all_styles() {
        let dir = std::env::temp_dir().join(format!("pkm-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.png");
        let pts: Vec<(f64, f64)> = (1..50)
            .map(|i| (i as f64 * 0.1, (i as f64 * 0.1).ln()))
            .collect();
        let c = Chart::new("Test μm ω", "r [-]", "f [Hz]")
            .log_x()
            .with(Series::new("solid", pts.clone(), LineStyle::Solid))
            .with(Series::new("dashed", pts.clone(), LineStyle::Dashed))
            .with(Series::new("markers", pts.clone(), LineStyle::Markers))
            .with(Series::new("both", pts, LineStyle::LineMarkers));
        write_png(&path, &[c.clone(), c], 2, (500, 400)).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(bytes.len() > 10_000);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn tick_format() {
        assert_eq!(format_tick(0.0, 1.0), "0");
        assert_eq!(format_tick(1.39e-17, 0.2), "0");
        assert_eq!(format_tick(1234.0, 1e4), "1234");
        assert_eq!(format_tick(0.25, 1.0), "0.25");
        assert_eq!(format_tick(2.5e-6, 1e-5), "2.50e-6");
    }
}
