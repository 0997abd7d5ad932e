//! What accuracy costs in time: render a scene at several sample counts, measure
//! each image's error against a high-sample reference, and fit the log-log slope
//! of error against time (and against spp).
//!
//! Conventions: the reference is rendered with `reference_spp` samples and a seed
//! derived from (but different from) the sweep's, so its noise is independent of
//! the images it judges; its own error (variance σ²/N_ref) adds to every row, so
//! keep `reference_spp` well above the largest count (default 4×). Errors are
//! [`super::film::root_mean_squared_error`] and
//! [`super::film::relative_rmse`]; time is the wall-clock seconds of each render.
//! Slopes are least-squares fits of `ln error` on `ln seconds` / `ln spp`; an
//! unbiased Monte Carlo estimator gives ≈ −1/2.

use super::film::{relative_rmse, root_mean_squared_error};
use super::{render, RenderOptions, RenderOutput, ShadowBackends};
use crate::accel::Intersector;
use crate::scene::Scene;
use crate::support::chart::{draw_chart, Chart, Series, SeriesStyle};
use crate::support::output::write_atomically;
use crate::{Error, Result};
use std::io::Write;
use std::path::Path;

/// One row of the sweep table.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SweepRow {
    /// Samples per pixel.
    pub spp: u32,
    /// Wall-clock seconds of the render.
    pub seconds: f64,
    /// RMSE against the reference.
    pub rmse: f64,
    /// RMSE divided by the reference's mean.
    pub relative_rmse: f64,
    /// Camera samples per second.
    pub samples_per_second: f64,
    /// Shadow segments traced.
    pub shadow_rays: u64,
}

/// The whole sweep.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SweepResult {
    /// Scene name, with `(hard)` / `(soft)` for a point / sphere first light.
    pub scene: String,
    /// One row per sample count, in the order asked.
    pub rows: Vec<SweepRow>,
    /// Samples per pixel of the reference.
    pub reference_spp: u32,
    /// Seconds the reference took.
    pub reference_seconds: f64,
    /// Least-squares slope of ln RMSE against ln seconds.
    pub slope_vs_time: f64,
    /// Least-squares slope of ln RMSE against ln spp.
    pub slope_vs_spp: f64,
}

/// Parse `1,4,16` into sample counts (each ≥ 1, at least two distinct).
pub fn parse_spp_list(text: &str) -> Result<Vec<u32>> {
    let mut list = Vec::new();
    for part in text.split(',') {
        let value: u32 = part.trim().parse().map_err(|_| {
            Error::input(format!("--sweep-spp: {part:?} is not a positive integer"))
        })?;
        if value == 0 || value > super::MAX_SPP {
            return Err(Error::input(format!(
                "--sweep-spp: {value} is not in 1..={}",
                super::MAX_SPP
            )));
        }
        list.push(value);
    }
    let mut distinct = list.clone();
    distinct.sort_unstable();
    distinct.dedup();
    if distinct.len() < 2 {
        return Err(Error::input(
            "--sweep-spp: needs at least two different sample counts to fit a slope",
        ));
    }
    Ok(list)
}

/// Least-squares slope of `ln y` on `ln x` (points with non-positive values skipped).
pub fn log_log_slope(points: &[(f64, f64)]) -> f64 {
    let logs: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    let n = logs.len() as f64;
    if logs.len() < 2 {
        return f64::NAN;
    }
    let mean_x = logs.iter().map(|p| p.0).sum::<f64>() / n;
    let mean_y = logs.iter().map(|p| p.1).sum::<f64>() / n;
    let covariance: f64 = logs.iter().map(|p| (p.0 - mean_x) * (p.1 - mean_y)).sum();
    let variance: f64 = logs.iter().map(|p| (p.0 - mean_x).powi(2)).sum();
    covariance / variance
}

/// Run the sweep; `base` gives seed, threads, progress (its `spp` is ignored).
/// Returns the table and the reference render.
pub fn sweep(
    scene: &Scene,
    tracer: &dyn Intersector,
    shadows: &ShadowBackends,
    spp_list: &[u32],
    reference_spp: u32,
    base: &RenderOptions,
) -> Result<(SweepResult, RenderOutput)> {
    let reference_options = RenderOptions {
        spp: reference_spp,
        seed: crate::sampling::rng::mix64(base.seed ^ 0x5245_4645_5245_4E43),
        want_mask: false,
        want_normals: false,
        ..base.clone()
    };
    let reference = render(scene, tracer, shadows, &reference_options)?;
    let mut rows = Vec::with_capacity(spp_list.len());
    for &spp in spp_list {
        let options = RenderOptions {
            spp,
            want_mask: false,
            want_normals: false,
            ..base.clone()
        };
        let image = render(scene, tracer, shadows, &options)?;
        rows.push(SweepRow {
            spp,
            seconds: image.stats.seconds,
            rmse: root_mean_squared_error(&image.rgb, &reference.rgb),
            relative_rmse: relative_rmse(&image.rgb, &reference.rgb),
            samples_per_second: image.stats.camera_rays as f64 / image.stats.seconds.max(1e-9),
            shadow_rays: image.stats.shadow_rays,
        });
    }
    let slope_vs_time =
        log_log_slope(&rows.iter().map(|r| (r.seconds, r.rmse)).collect::<Vec<_>>());
    let slope_vs_spp = log_log_slope(
        &rows
            .iter()
            .map(|r| (r.spp as f64, r.rmse))
            .collect::<Vec<_>>(),
    );
    Ok((
        SweepResult {
            scene: match scene.lights.first() {
                Some(crate::scene::Light::Point { .. }) => format!("{} (hard)", scene.name),
                Some(crate::scene::Light::Sphere { .. }) => format!("{} (soft)", scene.name),
                None => scene.name.clone(),
            },
            rows,
            reference_spp,
            reference_seconds: reference.stats.seconds,
            slope_vs_time,
            slope_vs_spp,
        },
        reference,
    ))
}

/// Write the table as CSV (header line, one row per count; atomic).
pub fn write_csv(path: &Path, result: &SweepResult) -> Result<()> {
    write_atomically(path, |file| {
        let mut text =
            String::from("spp,seconds,rmse,relative_rmse,samples_per_second,shadow_rays\n");
        for r in &result.rows {
            text.push_str(&format!(
                "{},{:.6},{:.8e},{:.8e},{:.1},{}\n",
                r.spp, r.seconds, r.rmse, r.relative_rmse, r.samples_per_second, r.shadow_rays
            ));
        }
        file.write_all(text.as_bytes())
            .map_err(|e| Error::runtime(format!("{}: {e}", path.display())))
    })
}

/// Write the result as one JSON object (atomic).
pub fn write_json(path: &Path, result: &SweepResult) -> Result<()> {
    let text = serde_json::to_string_pretty(result)
        .map_err(|e| Error::runtime(format!("cannot encode the sweep: {e}")))?;
    write_atomically(path, |file| {
        file.write_all(text.as_bytes())
            .map_err(|e| Error::runtime(format!("{}: {e}", path.display())))
    })
}

/// Draw the log-log plot of RMSE against seconds, one line per result with a
/// faded −1/2 guide line through its first point, as PNG (atomic).
pub fn write_plot(path: &Path, results: &[SweepResult]) -> Result<()> {
    let points = |result: &SweepResult| -> Vec<(f64, f64)> {
        result
            .rows
            .iter()
            .map(|row| (row.seconds.max(1e-6), row.rmse.max(1e-12)))
            .collect()
    };
    let last_second = results
        .iter()
        .flat_map(points)
        .map(|p| p.0)
        .fold(f64::NAN, f64::max);
    if last_second.is_nan() {
        return Err(Error::runtime("nothing to plot"));
    }
    let mut series = Vec::new();
    for (index, result) in results.iter().enumerate() {
        let measured = points(result);
        // Guide: RMSE ∝ seconds^(−1/2) through the first point, to the last time.
        if let Some(&(x0, y0)) = measured.first() {
            let guide = [x0, last_second].map(|x| (x, y0 * (x / x0).powf(-0.5)));
            series.push(Series::new("", guide.to_vec(), SeriesStyle::Guide, index));
        }
        let name = format!("{} (slope {:.2})", result.scene, result.slope_vs_time);
        series.push(Series::new(
            name,
            measured,
            SeriesStyle::LineAndMarkers,
            index,
        ));
    }
    let chart = Chart {
        title: "RMSE against render time (log-log)".into(),
        x_label: "seconds".into(),
        y_label: "RMSE".into(),
        log_x: true,
        log_y: true,
        series,
    };
    draw_chart(path, &chart, 800, 560)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slope_of_an_exact_power_law_is_its_exponent() {
        let points: Vec<(f64, f64)> = [1.0, 4.0, 16.0, 64.0]
            .iter()
            .map(|&x: &f64| (x, 3.0 * x.powf(-0.5)))
            .collect();
        assert!((log_log_slope(&points) + 0.5).abs() < 1e-12);
    }

    #[test]
    fn spp_lists_are_validated() {
        assert_eq!(parse_spp_list("1, 4,16").unwrap(), vec![1, 4, 16]);
        for bad in ["", "0,4", "4", "4,4", "x,1", "-1,2"] {
            assert!(matches!(parse_spp_list(bad), Err(Error::Input(_))), "{bad}");
        }
    }
}
