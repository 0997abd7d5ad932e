//! Line and scatter plots for the report (plotters, drawn into memory and written
//! as PNG atomically).
//!
//! Text needs a TrueType font: DejaVu Sans is registered at run time from the usual
//! system paths (plotters' `ab_glyph` backend has no font of its own). When none is
//! found the plot is drawn without any text rather than failing; the report's
//! caption then says what the axes are.

use super::image::Rgb8Image;
use crate::{Error, Result};
use plotters::coord::ranged1d::ValueFormatter;
use plotters::prelude::*;
use std::path::Path;

/// Register the plots' font once; true when text can be drawn
/// (see [`crate::support::plot_font`]).
pub fn fonts_available() -> bool {
    crate::support::plot_font::register_plot_font()
}

/// One named series of points.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend name.
    pub name: String,
    /// Points `(x, y)`.
    pub points: Vec<(f64, f64)>,
    /// Join the points with a line (else markers only).
    pub line: bool,
}

/// Axis description of a plot.
#[derive(Clone, Debug)]
pub struct PlotSpec<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// x-axis label.
    pub x_label: &'a str,
    /// y-axis label.
    pub y_label: &'a str,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis.
    pub log_y: bool,
}

const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn padded_range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let values: Vec<f64> = values
        .filter(|v| v.is_finite() && (!log || *v > 0.0))
        .collect();
    if values.is_empty() {
        return if log { (1e-3, 1.0) } else { (0.0, 1.0) };
    }
    let lo = values.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = values.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    if log {
        (lo / 1.5, hi * 1.5)
    } else {
        let pad = ((hi - lo) * 0.08).max(1e-9);
        (lo - pad, hi + pad)
    }
}

/// The drawable points of `series` on the axes of `spec` (finite, and positive
/// on a logarithmic axis).
fn drawable(series: &Series, spec: &PlotSpec) -> Vec<(f64, f64)> {
    series
        .points
        .iter()
        .copied()
        .filter(|p| {
            p.0.is_finite()
                && p.1.is_finite()
                && (!spec.log_x || p.0 > 0.0)
                && (!spec.log_y || p.1 > 0.0)
        })
        .collect()
}

/// Draw the mesh, every series (lines, markers, legend entries) and the legend
/// into a chart with axes of any scale.
fn draw_chart<'a, X, Y>(
    mut chart: ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    spec: &PlotSpec,
    series: &[Series],
    text: bool,
    failure: &dyn Fn(&dyn std::fmt::Display) -> Error,
) -> Result<()>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_desc(spec.x_label).y_desc(spec.y_label);
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(|e| failure(&e))?;
    for (index, s) in series.iter().enumerate() {
        let colour = COLOURS[index % COLOURS.len()];
        let points = drawable(s, spec);
        if s.line {
            chart
                .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))
                .map_err(|e| failure(&e))?;
        }
        let drawn = chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 4, colour.filled())))
            .map_err(|e| failure(&e))?;
        if text {
            drawn
                .label(s.name.clone())
                .legend(move |(x, y)| Circle::new((x + 8, y), 4, colour.filled()));
        }
    }
    if text {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(|e| failure(&e))?;
    }
    Ok(())
}

/// Draw `series` and write the PNG to `path` (`width × height` pixels).
pub fn plot(
    path: &Path,
    spec: &PlotSpec,
    series: &[Series],
    width: u32,
    height: u32,
) -> Result<()> {
    let text = fonts_available();
    // Axis ranges padded around every finite point (positive ones on a log axis).
    let (x0, x1) = padded_range(
        series.iter().flat_map(|s| s.points.iter().map(|p| p.0)),
        spec.log_x,
    );
    let (y0, y1) = padded_range(
        series.iter().flat_map(|s| s.points.iter().map(|p| p.1)),
        spec.log_y,
    );
    let mut buffer = vec![255u8; (width * height * 3) as usize];
    let failure =
        |e: &dyn std::fmt::Display| Error::runtime(format!("plot {}: {e}", path.display()));
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| failure(&e))?;
        let mut builder = ChartBuilder::on(&root);
        builder.margin(12);
        if text {
            builder
                .caption(spec.title, ("sans-serif", 18))
                .x_label_area_size(40)
                .y_label_area_size(60);
        } else {
            builder.x_label_area_size(4).y_label_area_size(4);
        }
        // One chart type per combination of axis scales.
        let built = |e| failure(&e);
        match (spec.log_x, spec.log_y) {
            (false, false) => {
                let chart = builder.build_cartesian_2d(x0..x1, y0..y1).map_err(built)?;
                draw_chart(chart, spec, series, text, &failure)?
            }
            (true, false) => {
                let chart = builder
                    .build_cartesian_2d((x0..x1).log_scale(), y0..y1)
                    .map_err(built)?;
                draw_chart(chart, spec, series, text, &failure)?
            }
            (false, true) => {
                let chart = builder
                    .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                    .map_err(built)?;
                draw_chart(chart, spec, series, text, &failure)?
            }
            (true, true) => {
                let chart = builder
                    .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
                    .map_err(built)?;
                draw_chart(chart, spec, series, text, &failure)?
            }
        }
        root.present().map_err(|e| failure(&e))?;
    }
    Rgb8Image {
        width,
        height,
        data: buffer,
    }
    .write_png(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plot_writes_a_png_of_the_requested_size_even_with_log_axes() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("plot.png");
        let series = [Series {
            name: "a".into(),
            points: vec![(1.0, 0.5), (10.0, 0.1), (100.0, 0.01), (0.0, f64::NAN)],
            line: true,
        }];
        let spec = PlotSpec {
            title: "t",
            x_label: "x",
            y_label: "y",
            log_x: true,
            log_y: true,
        };
        plot(&path, &spec, &series, 320, 200).unwrap();
        let decoded = image::open(&path).unwrap();
        assert_eq!((decoded.width(), decoded.height()), (320, 200));
    }
}
