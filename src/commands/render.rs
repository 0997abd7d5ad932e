//! `rayvis render SCENE -o OUT.exr|OUT.png`: render direct illumination with a
//! chosen visibility back end. `-o OUT.exr` writes the linear EXR and an sRGB PNG
//! beside it (same stem, exposure `--exposure` stops); `-o OUT.png` writes that
//! PNG alone. Optionally the visibility mask and the normals; with `--sweep-spp`
//! runs the error-versus-time sweep instead (see [`crate::render::sweep`]) and
//! writes `OUT.sweep.{csv,json,png}` plus the reference image as `-o` names it.
//! Every output path is checked before any work; stderr says which images were
//! written where.

use super::common::{print_json, SceneArgs};
use crate::accel::Intersector;
use crate::commands::visibility_choice::{ChosenVisibility, VisibilityChoice};
use crate::render::film::{
    is_exr, png_beside, write_data_png, write_exr, write_grey_png, write_png,
};
use crate::render::sweep::{parse_spp_list, sweep, write_csv, write_json, write_plot};
use crate::render::{render, EffectPlan, RenderOptions, RenderOutput, ShadowBackends};
use crate::scene::Scene;
use crate::support::output::check_output_path;
use crate::support::threads::with_threads;
use crate::visibility::Visibility;
use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// Arguments of `rayvis render`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scene file (.toml).
    pub scene: PathBuf,
    /// Output image: OUT.exr writes the linear RGB EXR and an sRGB PNG beside it
    /// (OUT.png); OUT.png writes the PNG alone (no EXR).
    #[arg(short = 'o', long = "output", value_name = "OUT.exr|OUT.png")]
    pub output: PathBuf,
    /// Camera samples per pixel.
    #[arg(long, default_value_t = 4)]
    pub spp: u32,
    /// Visibility back end for shadow segments (neural/hybrid/exact: camera rays
    /// and self-shadowing are ray traced by the ground truth, Embree, or the BVH
    /// in a build without Embree; exact uses the model's calibration from
    /// `rayvis calibrate`, or makes one for this run).
    #[arg(long, value_enum, default_value_t = VisibilityChoice::ground_truth())]
    pub visibility: VisibilityChoice,
    /// Trained model for `--visibility neural|hybrid|exact`: a .safetensors file, or
    /// a `rayvis train` run folder (its best.safetensors).
    #[arg(long, value_name = "MODEL")]
    pub model: Option<PathBuf>,
    /// Hybrid confidence τ ∈ [0, 0.5]: use the network where |σ(z) − 0.5| ≥ τ.
    #[arg(long, default_value_t = 0.1)]
    pub confidence: f32,
    /// Seed of every random stream.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Scene overrides.
    #[command(flatten)]
    pub scene_args: SceneArgs,
    /// Also write the visibility mask (fraction of unoccluded shadow samples per
    /// pixel) to this .exr or .png.
    #[arg(long, value_name = "OUT")]
    pub mask: Option<PathBuf>,
    /// Also write the normals (.exr: raw; .png: 0.5 + 0.5·n).
    #[arg(long, value_name = "OUT")]
    pub normals: Option<PathBuf>,
    /// PNG exposure in stops (scale 2^stops before the sRGB curve).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub exposure: f32,
    /// Run the error-versus-time sweep at these sample counts (e.g. 1,4,16,64,256).
    #[arg(long = "sweep-spp", value_name = "LIST")]
    pub sweep_spp: Option<String>,
    /// Samples per pixel of the sweep's reference (default 4 × the largest count).
    #[arg(long = "reference-spp")]
    pub reference_spp: Option<u32>,
    /// Override the camera's image width (pixels).
    #[arg(long)]
    pub width: Option<u32>,
    /// Override the camera's image height (pixels).
    #[arg(long)]
    pub height: Option<u32>,
    /// Overwrite existing outputs (and accept a model trained on another scene).
    #[arg(long)]
    pub force: bool,
    /// Keep sphere lights out of the camera's view (camera rays pass through
    /// them); by default a camera ray that reaches a sphere light returns its
    /// radiance, as in Mitsuba 3 and pbrt-v4.
    #[arg(long = "hide-lights")]
    pub hide_lights: bool,
    /// Print one JSON summary as the last line of stdout.
    #[arg(long)]
    pub json: bool,
}

/// Run `rayvis render`: check every argument and output path, load the scene,
/// build the back ends, then render once or run the sweep.
pub fn run(args: &Args) -> Result<()> {
    crate::support::clobber::set_force(args.force);
    let (images, sweep_plan) = check_arguments(args)?;
    let scene = load_scene(args)?;
    let plan = EffectPlan::for_render(&scene, args.hide_lights);
    for line in plan.lines() {
        eprintln!("effect: {line}");
    }
    let chosen = ChosenVisibility::build(
        args.visibility,
        &scene,
        args.model.as_deref(),
        args.confidence,
        args.force,
    )?;
    if chosen.learned_counts().is_some() {
        eprintln!(
            "effect: self-shadowing segments (leaving the occluder) are ray traced by {} \
             (thesis §6.2.1); receiver segments go to the {} back end",
            crate::accel::Backend::ground_truth().name(),
            args.visibility.name()
        );
    }
    let tracer = chosen.tracer.clone();
    let shadows = ShadowBackends {
        receiver: chosen.receiver.as_ref(),
        occluder: tracer.as_ref() as &dyn Visibility,
    };
    let render = Render {
        args,
        images,
        scene: &scene,
        tracer: tracer.as_ref(),
        shadows: &shadows,
        options: RenderOptions {
            spp: args.spp,
            seed: args.seed,
            threads: None,
            want_mask: args.mask.is_some(),
            want_normals: args.normals.is_some(),
            progress: true,
            hide_lights: args.hide_lights,
        },
        plan: &plan,
    };
    match sweep_plan {
        Some((list, reference_spp)) => render.sweep(&list, reference_spp),
        None => render.once(&chosen),
    }
}

/// The images `-o` asks for: the EXR (when it names one) and the PNG.
struct Images {
    /// The linear EXR, for `-o OUT.exr`.
    exr: Option<PathBuf>,
    /// The sRGB PNG: beside the EXR, or `-o OUT.png` itself.
    png: PathBuf,
}

impl Images {
    /// The images for `output`, or an input error for any other extension.
    fn for_output(output: &Path) -> Result<Images> {
        if is_exr(output) {
            return Ok(Images {
                exr: Some(output.to_path_buf()),
                png: png_beside(output),
            });
        }
        if output
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("png"))
        {
            return Ok(Images {
                exr: None,
                png: output.to_path_buf(),
            });
        }
        Err(Error::in_file(
            output,
            "-o: the output must end in .exr (the linear EXR and a PNG beside it) or .png (the PNG alone)",
        ))
    }

    /// The paths to check before any work.
    fn paths(&self) -> Vec<PathBuf> {
        self.exr.iter().chain([&self.png]).cloned().collect()
    }

    /// Write the image: the EXR (if asked for), then the PNG; say where.
    fn write(&self, width: u32, height: u32, rgb: &[[f32; 3]], exposure: f32) -> Result<()> {
        if let Some(exr) = &self.exr {
            write_exr(exr, width, height, rgb)?;
        }
        write_png(&self.png, width, height, rgb, exposure)?;
        match &self.exr {
            Some(exr) => eprintln!(
                "wrote {} (linear) and {} (sRGB)",
                exr.display(),
                self.png.display()
            ),
            None => eprintln!(
                "wrote {} (sRGB; no EXR: name the output .exr for the linear image too)",
                self.png.display()
            ),
        }
        Ok(())
    }
}

/// Everything a render or a sweep needs once the arguments are checked.
struct Render<'a> {
    args: &'a Args,
    images: Images,
    scene: &'a Scene,
    tracer: &'a dyn Intersector,
    shadows: &'a ShadowBackends<'a>,
    options: RenderOptions,
    plan: &'a EffectPlan,
}

/// The images and the sweep's sample counts and reference spp (when
/// `--sweep-spp` is given).
type Checked = (Images, Option<(Vec<u32>, u32)>);

/// Check the arguments and every output path before any work.
fn check_arguments(args: &Args) -> Result<Checked> {
    let images = Images::for_output(&args.output)?;
    if !args.exposure.is_finite() {
        return Err(Error::input("--exposure: must be finite"));
    }
    let sweep_list = args.sweep_spp.as_deref().map(parse_spp_list).transpose()?;
    let mut outputs = images.paths();
    let mut sweep_plan = None;
    if let Some(list) = sweep_list {
        outputs.extend(sweep_paths(&args.output));
        let largest = *list.iter().max().unwrap_or(&1);
        let reference = args.reference_spp.unwrap_or(largest.saturating_mul(4));
        if reference == 0 || reference > crate::render::MAX_SPP {
            return Err(Error::input(format!(
                "--reference-spp: must be in 1..={}",
                crate::render::MAX_SPP
            )));
        }
        sweep_plan = Some((list, reference));
    }
    outputs.extend(args.mask.iter().cloned());
    outputs.extend(args.normals.iter().cloned());
    for path in &outputs {
        check_output_path(path, args.force)?;
    }
    Ok((images, sweep_plan))
}

/// The scene with the overrides and the resolution of the command line.
fn load_scene(args: &Args) -> Result<Scene> {
    let mut scene = args.scene_args.load(&args.scene)?;
    if let Some(width) = args.width {
        scene.camera.width = width;
    }
    if let Some(height) = args.height {
        scene.camera.height = height;
    }
    Ok(scene)
}

impl Render<'_> {
    /// One render: the EXR, its PNG, the optional mask and normals, a summary
    /// (with the learned back end's query counts, read after the render).
    fn once(&self, chosen: &ChosenVisibility) -> Result<()> {
        let args = self.args;
        let output = with_threads(args.threads, || {
            render(self.scene, self.tracer, self.shadows, &self.options)
        })??;
        let (width, height) = (output.width, output.height);
        self.images
            .write(width, height, &output.rgb, args.exposure)?;
        write_by_products(args, &output)?;
        let stats = &output.stats;
        let rate = stats.camera_rays as f64 / stats.seconds.max(1e-9);
        eprintln!(
            "rendered {width}×{height} at {} spp in {:.3} s: {} camera rays ({} traced), {} \
             shadow rays ({:.2} M samples/s)",
            args.spp,
            stats.seconds,
            stats.camera_rays,
            stats.camera_rays_traced,
            stats.shadow_rays,
            rate * 1e-6
        );
        if args.json {
            print_json(&serde_json::json!({
                "out": args.output,
                "exr": self.images.exr,
                "png": self.images.png,
                "spp": args.spp,
                "seconds": stats.seconds,
                "camera_rays": stats.camera_rays,
                "camera_rays_traced": stats.camera_rays_traced,
                "shadow_rays": stats.shadow_rays,
                "samples_per_second": rate,
                "visibility": args.visibility,
                "learned_queries": chosen.learned_counts(),
                "exact_calibration": chosen.calibration.as_ref().map(|(c, _)| c),
                "exact_calibration_source": chosen.calibration.as_ref().map(|(_, s)| s),
                "hide_lights": args.hide_lights,
                "threads": args.threads,
                "width": width,
                "height": height,
                "stats": stats,
                "effects": self.plan,
                "mask": args.mask,
                "normals": args.normals,
            }));
        }
        Ok(())
    }

    /// The error-against-time sweep: its table, JSON and plot, and the reference.
    fn sweep(&self, list: &[u32], reference_spp: u32) -> Result<()> {
        let args = self.args;
        let (result, reference) = with_threads(args.threads, || {
            sweep(
                self.scene,
                self.tracer,
                self.shadows,
                list,
                reference_spp,
                &self.options,
            )
        })??;
        let [csv, json, plot] = sweep_paths(&args.output);
        let (width, height) = (reference.width, reference.height);
        self.images
            .write(width, height, &reference.rgb, args.exposure)?;
        write_csv(&csv, &result)?;
        write_json(&json, &result)?;
        write_plot(&plot, std::slice::from_ref(&result))?;
        for row in &result.rows {
            eprintln!(
                "spp {:>6}  {:>9.3} s  RMSE {:.4e}  rel {:.4e}  {:.2} M samples/s",
                row.spp,
                row.seconds,
                row.rmse,
                row.relative_rmse,
                row.samples_per_second * 1e-6
            );
        }
        eprintln!(
            "slope of RMSE: {:.3} vs time, {:.3} vs spp (−0.5 expected)",
            result.slope_vs_time, result.slope_vs_spp
        );
        if args.json {
            print_json(&serde_json::json!({
                "out": args.output,
                "csv": csv,
                "json": json,
                "plot": plot,
                "reference_spp": result.reference_spp,
                "rows": result.rows,
                "slope_vs_time": result.slope_vs_time,
                "slope_vs_spp": result.slope_vs_spp,
                "visibility": args.visibility,
                "hide_lights": args.hide_lights,
                "effects": self.plan,
            }));
        }
        Ok(())
    }
}

/// The visibility mask and the normals, where asked for.
fn write_by_products(args: &Args, output: &RenderOutput) -> Result<()> {
    let (width, height) = (output.width, output.height);
    if let (Some(path), Some(mask)) = (&args.mask, &output.visibility_mask) {
        if is_exr(path) {
            let grey: Vec<[f32; 3]> = mask.iter().map(|&m| [m; 3]).collect();
            write_exr(path, width, height, &grey)?;
        } else {
            write_grey_png(path, width, height, mask)?;
        }
    }
    if let (Some(path), Some(normals)) = (&args.normals, &output.normals) {
        if is_exr(path) {
            write_exr(path, width, height, normals)?;
        } else {
            let encoded: Vec<[f32; 3]> = normals
                .iter()
                .map(|n| n.map(|c| if n == &[0.0; 3] { 0.0 } else { 0.5 + 0.5 * c }))
                .collect();
            // Encoded normals are data, not radiance: no sRGB curve.
            write_data_png(path, width, height, &encoded)?;
        }
    }
    Ok(())
}

/// `OUT.sweep.csv`, `OUT.sweep.json`, `OUT.sweep.png`.
fn sweep_paths(output: &Path) -> [PathBuf; 3] {
    ["sweep.csv", "sweep.json", "sweep.png"].map(|ext| output.with_extension(ext))
}
