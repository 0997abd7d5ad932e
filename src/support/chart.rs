//! The one chart builder: line and scatter charts drawn with plotters into memory
//! and written as PNG atomically, used by the training curves, the spp sweep, the
//! evaluation report and the frontier.
//!
//! Contract. A [`Chart`] is one panel: a title, axis labels, linear or logarithmic
//! axes and a list of [`Series`]. [`draw_charts`] draws panels side by side into one
//! image. Axis ranges cover every finite point (positive ones on a log axis) with a
//! small margin; points that cannot be drawn are skipped, never an error. Colours
//! come from one palette by index, so the same index means the same colour in every
//! chart. Text needs the plot font ([`super::plot_font`]); without it the chart is
//! drawn without any text rather than failing.

use super::png::{write_png, PngPixels};
use crate::{Error, Result};
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SeriesStyle {
    /// Markers only.
    Markers,
    /// A line through the points, with markers.
    LineAndMarkers,
    /// A thin, faded line without markers or legend entry (guides, fits).
    Guide,
}

/// One named series of points.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend name.
    pub name: String,
    /// Points `(x, y)`.
    pub points: Vec<(f64, f64)>,
    /// How it is drawn.
    pub style: SeriesStyle,
    /// Index into the palette (series that belong together share one).
    pub colour: usize,
}

impl Series {
    /// A series of `style` in palette colour `colour`.
    pub fn new(
        name: impl Into<String>,
        points: Vec<(f64, f64)>,
        style: SeriesStyle,
        colour: usize,
    ) -> Series {
        Series {
            name: name.into(),
            points,
            style,
            colour,
        }
    }
}

/// One panel: its text, its axes and its series.
#[derive(Clone, Debug)]
pub struct Chart {
    /// Title above the panel.
    pub title: String,
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis.
    pub log_y: bool,
    /// What to draw.
    pub series: Vec<Series>,
}

/// The palette (Tableau 10's first eight): index 0 blue, 1 orange, 2 green, 3 red.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// Draw one chart into a `width × height` PNG at `path`.
pub fn draw_chart(path: &Path, chart: &Chart, width: u32, height: u32) -> Result<()> {
    draw_charts(path, std::slice::from_ref(chart), width, height)
}

/// Draw `charts` side by side (equal widths) into a `width × height` PNG at `path`.
pub fn draw_charts(path: &Path, charts: &[Chart], width: u32, height: u32) -> Result<()> {
    let text = super::plot_font::register_plot_font();
    let mut pixels = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (width, height)).into_drawing_area();
        let drawn = root.fill(&WHITE).map_err(|e| e.to_string()).and_then(|()| {
            let panels = root.split_evenly((1, charts.len().max(1)));
            for (panel, chart) in panels.iter().zip(charts) {
                draw_panel(panel, chart, text)?;
            }
            root.present().map_err(|e| e.to_string())
        });
        drawn.map_err(|e| Error::runtime(format!("{}: cannot draw: {e}", path.display())))?;
    }
    write_png(path, width, height, &pixels, PngPixels::Rgb8)
}

/// The axis range that shows every usable value with a margin: a factor 1.5 on a
/// log axis, 8 % of the span on a linear one; a unit range when nothing is usable.
fn padded_range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let usable = |v: &f64| v.is_finite() && (!log || *v > 0.0);
    let (low, high) = values
        .filter(usable)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    match (low.is_finite(), log) {
        (false, true) => (1e-3, 1.0),
        (false, false) => (0.0, 1.0),
        (true, true) => (low / 1.5, high * 1.5),
        (true, false) => {
            let pad = ((high - low) * 0.08).max(1e-9);
            (low - pad, high + pad)
        }
    }
}

/// A short tick label: three significant decimals, trailing zeros dropped, and
/// scientific notation outside [1e-3, 1e4) (log axes land on values like 0.3000000004).
fn tick_label(value: f64) -> String {
    let magnitude = value.abs();
    if value != 0.0 && !(1e-3..1e4).contains(&magnitude) {
        return format!("{value:.1e}");
    }
    let fixed = format!("{value:.3}");
    let trimmed = fixed.trim_end_matches('0').trim_end_matches('.');
    if trimmed == "-0" {
        "0".into()
    } else {
        trimmed.to_string()
    }
}

type Panel<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

fn draw_panel(panel: &Panel, chart: &Chart, text: bool) -> std::result::Result<(), String> {
    let points = || chart.series.iter().flat_map(|s| s.points.iter().copied());
    let (x0, x1) = padded_range(points().map(|p| p.0), chart.log_x);
    let (y0, y1) = padded_range(points().map(|p| p.1), chart.log_y);
    let mut builder = ChartBuilder::on(panel);
    builder.margin(14);
    if text {
        builder
            .caption(&chart.title, ("sans-serif", 18))
            .x_label_area_size(40)
            .y_label_area_size(62);
    } else {
        builder.x_label_area_size(4).y_label_area_size(4);
    }
    let error = |e: &dyn std::fmt::Display| e.to_string();
    // The four axis combinations are four coordinate types: one generic body.
    match (chart.log_x, chart.log_y) {
        (false, false) => draw_series(
            builder
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| error(&e))?,
            chart,
            text,
        ),
        (true, false) => draw_series(
            builder
                .build_cartesian_2d((x0..x1).log_scale(), y0..y1)
                .map_err(|e| error(&e))?,
            chart,
            text,
        ),
        (false, true) => draw_series(
            builder
                .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                .map_err(|e| error(&e))?,
            chart,
            text,
        ),
        (true, true) => draw_series(
            builder
                .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
                .map_err(|e| error(&e))?,
            chart,
            text,
        ),
    }
}

fn draw_series<'a, X, Y>(
    mut context: ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    chart: &Chart,
    text: bool,
) -> std::result::Result<(), String>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let error = |e: &dyn std::fmt::Display| e.to_string();
    // Axes and grid, with labels only when text can be drawn.
    let mut mesh = context.configure_mesh();
    if text {
        mesh.x_desc(chart.x_label.as_str())
            .y_desc(chart.y_label.as_str())
            .x_label_formatter(&|v| tick_label(*v))
            .y_label_formatter(&|v| tick_label(*v));
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(|e| error(&e))?;
    let mut labelled = false;
    for series in &chart.series {
        let colour = PALETTE[series.colour % PALETTE.len()];
        // Only points the axes can show: finite, and positive on a log axis.
        let points: Vec<(f64, f64)> = series
            .points
            .iter()
            .copied()
            .filter(|&(x, y)| {
                x.is_finite()
                    && y.is_finite()
                    && (!chart.log_x || x > 0.0)
                    && (!chart.log_y || y > 0.0)
            })
            .collect();
        if series.style == SeriesStyle::Guide {
            context
                .draw_series(LineSeries::new(points, colour.mix(0.4).stroke_width(1)))
                .map_err(|e| error(&e))?;
            continue;
        }
        if series.style == SeriesStyle::LineAndMarkers {
            context
                .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))
                .map_err(|e| error(&e))?;
        }
        let drawn = context
            .draw_series(points.iter().map(|&p| Circle::new(p, 4, colour.filled())))
            .map_err(|e| error(&e))?;
        if text && !series.name.is_empty() {
            labelled = true;
            drawn
                .label(series.name.clone())
                .legend(move |(x, y)| Circle::new((x + 8, y), 4, colour.filled()));
        }
    }
    if labelled {
        context
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(|e| error(&e))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick_label(0.30000000000000004), "0.3");
        assert_eq!(tick_label(2.0), "2");
        assert_eq!(tick_label(0.0), "0");
        assert_eq!(tick_label(1234.5), "1234.5");
        assert_eq!(tick_label(2.5e-5), "2.5e-5");
        assert_eq!(tick_label(3e6), "3.0e6");
    }

    #[test]
    fn ranges_cover_the_usable_values_with_a_margin() {
        let (low, high) = padded_range([1.0, 3.0, f64::NAN].into_iter(), false);
        assert!((low - (1.0 - 0.16)).abs() < 1e-12 && (high - (3.0 + 0.16)).abs() < 1e-12);
        // On a log axis, zero and negatives are not usable.
        let (low, high) = padded_range([0.0, -1.0, 0.01, 10.0].into_iter(), true);
        assert!((low - 0.01 / 1.5).abs() < 1e-12 && (high - 15.0).abs() < 1e-12);
        assert_eq!(padded_range(std::iter::empty(), true), (1e-3, 1.0));
    }

    #[test]
    fn a_chart_with_every_style_and_axis_is_written_as_a_png_of_its_size() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("chart.png");
        let series = vec![
            Series::new(
                "a",
                vec![(1.0, 2.0), (2.0, 3.0), (f64::NAN, 1.0)],
                SeriesStyle::LineAndMarkers,
                0,
            ),
            Series::new("b", vec![(1.5, 0.0), (3.0, 5.0)], SeriesStyle::Markers, 3),
            Series::new("", vec![(1.0, 1.0), (3.0, 0.5)], SeriesStyle::Guide, 0),
        ];
        let charts: Vec<Chart> = [(false, false), (true, false), (false, true), (true, true)]
            .into_iter()
            .map(|(log_x, log_y)| Chart {
                title: "t".into(),
                x_label: "x".into(),
                y_label: "y".into(),
                log_x,
                log_y,
                series: series.clone(),
            })
            .collect();
        draw_charts(&path, &charts, 640, 200).unwrap();
        let image = image::open(&path).unwrap();
        assert_eq!((image.width(), image.height()), (640, 200));
        // Something other than the white background was drawn.
        assert!(image.to_rgb8().pixels().any(|p| p.0 != [255, 255, 255]));
    }
}
