//! SVG charts (plotters): one [`Chart`] type for every plot the simulator
//! writes, so that axes, units, legends and styles are set in one place.
//!
//! A chart is a title, two axis labels with their units, and series; each
//! series has a label (its legend entry) and a [`Style`]. The SVG carries the
//! labels as text, so a test can find every series in it. The legend is
//! drawn beside the plot, so it hides no data.

use std::io;
use std::path::Path;

use plotters::prelude::*;

use crate::output::AtomicFile;

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Style {
    /// A solid line through the points in order.
    Line,
    /// Small filled dots (stable analytic roots, phase portraits).
    Dots,
    /// Small hollow dots (unstable analytic roots).
    HollowDots,
    /// Triangles (a sweep with the detuning rising).
    Up,
    /// Crosses (a sweep with the detuning falling).
    Down,
    /// Vertical bars from zero (histograms).
    Bars,
    /// A dashed line (limits: the slab model's kinematic validity).
    Dashed,
}

/// One series of a chart.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend entry.
    pub label: String,
    /// Points (x, y) in the axes' units.
    pub points: Vec<(f64, f64)>,
    /// How it is drawn.
    pub style: Style,
    /// Index into the palette: series of one case share a colour.
    pub color: usize,
}

/// A chart to write as SVG.
#[derive(Clone, Debug, Default)]
pub struct Chart {
    /// Title.
    pub title: String,
    /// x axis, with its unit.
    pub x_label: String,
    /// y axis, with its unit.
    pub y_label: String,
    /// The series.
    pub series: Vec<Series>,
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x8c, 0x56, 0x4b),
];

/// The palette's colour `color` (modulo its length) as CSS `#rrggbb`: the
/// report's interactive plots draw a series in its SVG's colour.
pub fn css_color(color: usize) -> String {
    let RGBColor(r, g, b) = PALETTE[color % PALETTE.len()];
    format!("#{r:02x}{g:02x}{b:02x}")
}

/// The legend's mark of a series of `style` in colour `c` at `(x, y)`.
fn legend_mark<DB: DrawingBackend>(
    style: Style,
    c: RGBColor,
    (x, y): (i32, i32),
) -> DynElement<'static, DB, (i32, i32)> {
    match style {
        Style::Line => PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)).into_dyn(),
        Style::Dashed => {
            plotters::element::DashedPathElement::new(vec![(x, y), (x + 20, y)], 6, 4, c.stroke_width(2)).into_dyn()
        }
        Style::HollowDots => Circle::new((x + 10, y), 3, c.stroke_width(1)).into_dyn(),
        Style::Up => TriangleMarker::new((x + 10, y), 5, c.filled()).into_dyn(),
        Style::Down => Cross::new((x + 10, y), 5, c.stroke_width(2)).into_dyn(),
        Style::Dots | Style::Bars => Circle::new((x + 10, y), 3, c.filled()).into_dyn(),
    }
}

/// Tick labels with enough digits to tell ticks ~`span`/20 apart (plotters'
/// own labels repeat one value when a range is tiny against its values):
/// fixed-point to four decimals, scientific below that.
fn tick_format(span: f64) -> impl Fn(&f64) -> String {
    let decimals = if span > 0.0 && span.is_finite() { (-(span / 20.0).log10().floor()).max(0.0) as usize } else { 0 };
    move |v: &f64| {
        // A tick at zero lands a round-off off it: "0", not "-1.62e-27".
        let v = &if v.abs() < 1e-9 * span { 0.0 } else { *v };
        if decimals > 4 {
            format!("{v:.2e}")
        } else {
            format!("{v:.decimals$}")
        }
    }
}

/// How far beyond the data (as a share of their largest |value|) a limit line
/// may widen a chart's range.
const LIMIT_REACH: f64 = 0.5;

fn err(e: impl std::fmt::Display) -> io::Error {
    io::Error::other(e.to_string())
}

impl Chart {
    /// A chart with no series yet.
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self { title: title.into(), x_label: x_label.into(), y_label: y_label.into(), series: Vec::new() }
    }

    /// Adds a series (non-finite points are left out).
    pub fn add(&mut self, label: &str, style: Style, color: usize, points: Vec<(f64, f64)>) -> &mut Self {
        let points = points.into_iter().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
        self.series.push(Series { label: label.into(), points, style, color });
        self
    }

    /// The ranges of all points, widened a little (and made non-empty). A
    /// limit ([`Style::Dashed`]) widens them only where it lies within
    /// [`LIMIT_REACH`] times the data's extent: a limit far above the data
    /// would flatten them, and is named in the legend instead.
    fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for &(x, y) in self.series.iter().filter(|s| s.style != Style::Dashed).flat_map(|s| s.points.iter()) {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
        if !(y0.is_finite() && y1.is_finite()) {
            for &(x, y) in self.series.iter().flat_map(|s| s.points.iter()) {
                (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
            }
        }
        let (lo, hi) = (y0 - LIMIT_REACH * y0.abs(), y1 + LIMIT_REACH * y1.abs());
        for &(_, y) in self.series.iter().filter(|s| s.style == Style::Dashed).flat_map(|s| s.points.iter()) {
            if (lo..=hi).contains(&y) {
                (y0, y1) = (y0.min(y), y1.max(y));
            }
        }
        if self.series.iter().any(|s| s.style == Style::Bars) {
            y0 = y0.min(0.0);
        }
        let widen = |lo: f64, hi: f64| {
            if !(lo.is_finite() && hi.is_finite()) {
                (0.0, 1.0)
            } else if hi - lo < 1e-300 {
                (lo - 0.5 * lo.abs().max(1e-12), hi + 0.5 * hi.abs().max(1e-12))
            } else {
                let m = 0.04 * (hi - lo);
                (lo - m, hi + m)
            }
        };
        (widen(x0, x1), widen(y0, y1))
    }

    /// The SVG text.
    pub fn svg(&self) -> io::Result<String> {
        panels_svg(std::slice::from_ref(self))
    }

    /// Height of this chart's panel: the plot's, or more when its legend
    /// (one [`LEGEND_ROW`] a series) is longer than the plot is high.
    fn height(&self) -> u32 {
        PLOT_HEIGHT.max(LEGEND_TOP as u32 + LEGEND_ROW as u32 * self.series.len() as u32 + 20)
    }

    /// Draws the chart on `root` and its legend on `legend` (beside it).
    fn draw(&self, root: &Area<'_>, legend: &Area<'_>) -> io::Result<()> {
        let ((x0, x1), (y0, y1)) = self.ranges();
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 22))
            .margin(14)
            .x_label_area_size(50)
            .y_label_area_size(90)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        let (fx, fy) = (tick_format(x1 - x0), tick_format(y1 - y0));
        chart
            .configure_mesh()
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err)?;
        let bar_width = 0.4 * (x1 - x0) / self.series.iter().map(|s| s.points.len()).max().unwrap_or(1).max(1) as f64;
        for s in &self.series {
            let c = PALETTE[s.color % PALETTE.len()];
            let in_range = |p: &(f64, f64)| s.style != Style::Dashed || (y0..=y1).contains(&p.1);
            let pts = s.points.iter().copied().filter(in_range).collect::<Vec<_>>().into_iter();
            match s.style {
                Style::Line => chart.draw_series(LineSeries::new(pts, c.stroke_width(2))),
                Style::Dashed => chart.draw_series(DashedLineSeries::new(pts, 8, 6, c.stroke_width(2))),
                Style::Dots => chart.draw_series(pts.map(|p| Circle::new(p, 2, c.filled()))),
                Style::HollowDots => chart.draw_series(pts.map(|p| Circle::new(p, 2, c.stroke_width(1)))),
                Style::Up => chart.draw_series(pts.map(|p| TriangleMarker::new(p, 5, c.filled()))),
                Style::Down => chart.draw_series(pts.map(|p| Cross::new(p, 5, c.stroke_width(2)))),
                Style::Bars => chart.draw_series(
                    pts.map(|(x, y)| Rectangle::new([(x - bar_width, 0.0), (x + bar_width, y)], c.filled())),
                ),
            }
            .map_err(err)?;
        }
        // The legend beside the plot, never over it: no corner of a plot is
        // sure to be empty (a resonance peak, an envelope, a grid of points).
        for (i, s) in self.series.iter().enumerate() {
            let outside = s.points.iter().any(|p| !(y0..=y1).contains(&p.1));
            let label = if s.style == Style::Dashed && outside {
                format!("{} (partly or wholly outside the plotted range)", s.label)
            } else {
                s.label.clone()
            };
            let y = LEGEND_TOP + LEGEND_ROW * i as i32;
            legend.draw(&legend_mark(s.style, PALETTE[s.color % PALETTE.len()], (8, y))).map_err(err)?;
            legend.draw(&Text::new(label, (36, y - 7), ("sans-serif", 14))).map_err(err)?;
        }
        Ok(())
    }

    /// Writes the SVG to `path` (atomically).
    pub fn write(&self, path: &Path) -> io::Result<()> {
        AtomicFile::write_all(path, &self.svg()?)
    }
}

/// A drawing area of an SVG chart.
type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

/// Width of the plot, and of the legend beside it.
const PLOT_WIDTH: u32 = 960;
/// See [`PLOT_WIDTH`].
const LEGEND_WIDTH: u32 = 620;
/// Least height of a panel.
const PLOT_HEIGHT: u32 = 560;
/// The legend's first row and its spacing, pixels.
const LEGEND_TOP: i32 = 40;
/// See [`LEGEND_TOP`].
const LEGEND_ROW: i32 = 20;

/// One SVG of `charts` stacked as panels, top to bottom, each with its own
/// axes and legend (where one chart would draw series over each other).
pub fn panels_svg(charts: &[Chart]) -> io::Result<String> {
    let mut out = String::new();
    {
        let height = charts.iter().map(Chart::height).sum::<u32>().max(1);
        let whole = SVGBackend::with_string(&mut out, (PLOT_WIDTH + LEGEND_WIDTH, height)).into_drawing_area();
        whole.fill(&WHITE).map_err(err)?;
        let mut rest = whole.clone();
        for c in charts {
            let (panel, below) = rest.split_vertically(c.height());
            let (root, legend) = panel.split_horizontally(PLOT_WIDTH);
            c.draw(&root, &legend)?;
            rest = below;
        }
        whole.present().map_err(err)?;
    }
    Ok(out)
}

/// Writes [`panels_svg`] of `charts` to `path` (atomically).
pub fn write_panels(charts: &[Chart], path: &Path) -> io::Result<()> {
    AtomicFile::write_all(path, &panels_svg(charts)?)
}
