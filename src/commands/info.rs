//! `rayvis info PATH [--json] [--export-obj OUT.obj]`: describe a scene (`.toml`)
//! or a bare mesh (`.obj`, normalised with the default α and placed in the
//! thesis set-up), after the scene overrides.
//!
//! Reports triangle and degenerate-triangle counts, bounds before and after
//! normalisation, the normalisation, lights, camera, receivers, albedo, sampling
//! parameters and the effect plan. `--export-obj` writes the occluder as it stands
//! in the scene (world space, after normalisation; analytic spheres tessellated,
//! said so in the file), atomically.

use crate::commands::common::{print_json, SceneArgs};
use crate::render::effects::EffectPlan;
use crate::scene::{mesh, Bounds, Scene};
use crate::support::output::{check_output_path, write_atomically};
use crate::{Error, Result};
use serde_json::json;
use std::path::{Path, PathBuf};

/// Arguments of `rayvis info`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A scene file (.toml) or a mesh (.obj).
    pub path: PathBuf,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// Write the occluder, in world space after normalisation, to this OBJ file.
    #[arg(long = "export-obj", value_name = "OUT.obj")]
    pub export_obj: Option<PathBuf>,
    /// Overwrite the `--export-obj` file if it exists.
    #[arg(long)]
    pub force: bool,
    /// Scene overrides.
    #[command(flatten)]
    pub scene: SceneArgs,
}

/// Run `rayvis info`.
pub fn run(args: &Args) -> Result<()> {
    crate::support::clobber::set_force(args.force);
    if let Some(out) = &args.export_obj {
        check_output_path(out, args.force)?;
    }
    let scene = args.scene.load(&args.path)?;
    let degenerate = mesh::count_degenerate(&scene.geometry);
    let effects = EffectPlan::for_scene(&scene).lines();
    if let Some(out) = &args.export_obj {
        let header = format!(
            "rayvis info --export-obj: occluder of {} in world space after normalisation\n\
             (scale {}, translation {}); {} triangles, {} analytic sphere(s) tessellated",
            scene.source.display(),
            scene.normalisation.scale,
            scene.normalisation.translation,
            scene.geometry.triangle_count(),
            scene.geometry.spheres.len()
        );
        write_atomically(out, |file| {
            mesh::write_obj(file, &scene.geometry, &header)
                .map_err(|e| Error::in_file(out, format!("cannot write: {e}")))
        })?;
    }
    if args.json {
        print_json(&summary_json(
            &scene,
            degenerate,
            &effects,
            args.export_obj.as_deref(),
        ));
    } else {
        print_text(&scene, degenerate, &effects, args.export_obj.as_deref());
    }
    Ok(())
}

fn bounds_json(bounds: &Bounds) -> serde_json::Value {
    json!({ "min": bounds.min, "max": bounds.max })
}

/// The `--json` object.
pub fn summary_json(
    scene: &Scene,
    degenerate: usize,
    effects: &[String],
    export: Option<&Path>,
) -> serde_json::Value {
    let n = &scene.normalisation;
    json!({
        "name": scene.name,
        "source": scene.source,
        "content_hash": scene.content_hash,
        "triangles": scene.geometry.triangle_count(),
        "vertices": scene.geometry.positions.len(),
        "spheres": scene.geometry.spheres,
        "degenerate_triangles": degenerate,
        "source_bounds": bounds_json(&n.source_bounds),
        "bounds": bounds_json(&scene.geometry.bounds()),
        "normalisation": {
            "alpha": n.alpha,
            "r_min": n.r_min,
            "scale": n.scale,
            "translation": n.translation,
        },
        "sampling": scene.sampling,
        "lights": scene.lights,
        "camera": scene.camera,
        "receivers": scene.receivers,
        "albedo": scene.albedo,
        "effects": effects,
        "export_obj": export,
    })
}

fn print_text(scene: &Scene, degenerate: usize, effects: &[String], export: Option<&Path>) {
    let n = &scene.normalisation;
    let bounds = scene.geometry.bounds();
    println!("scene      {} ({})", scene.name, scene.source.display());
    println!("hash       {}", scene.content_hash);
    println!(
        "occluder   {} triangles ({} degenerate), {} vertices, {} analytic sphere(s)",
        scene.geometry.triangle_count(),
        degenerate,
        scene.geometry.positions.len(),
        scene.geometry.spheres.len()
    );
    for sphere in &scene.geometry.spheres {
        println!(
            "  sphere   centre {} radius {}",
            sphere.center, sphere.radius
        );
    }
    println!(
        "bounds     source {} .. {}\n           scene  {} .. {}",
        n.source_bounds.min, n.source_bounds.max, bounds.min, bounds.max
    );
    println!(
        "normalise  alpha {} r_min {} scale {} translation {}  ((1+alpha)*half_diagonal = {})",
        n.alpha,
        n.r_min,
        n.scale,
        n.translation,
        (1.0 + n.alpha) * bounds.half_diagonal()
    );
    let s = &scene.sampling;
    println!(
        "sampling   r_min {} r_max {} radial {:?} sampler {:?}",
        s.r_min, s.r_max, s.radial, s.sampler
    );
    if scene.lights.is_empty() {
        println!("lights     none (the image is black)");
    }
    for light in &scene.lights {
        match light {
            crate::scene::Light::Point {
                position,
                intensity,
            } => println!("light      point at {position}, intensity {intensity}"),
            crate::scene::Light::Sphere {
                center,
                radius,
                radiance,
            } => println!("light      sphere at {center}, radius {radius}, radiance {radiance}"),
        }
    }
    for receiver in &scene.receivers {
        match receiver {
            crate::scene::Receiver::Plane { point, normal } => {
                println!("receiver   plane through {point}, normal {normal}")
            }
        }
    }
    let c = &scene.camera;
    println!(
        "camera     eye {} target {} up {} fov_y {}° {}×{}",
        c.eye, c.target, c.up, c.fov_y_deg, c.width, c.height
    );
    println!(
        "albedo     occluder {} receiver {}",
        scene.albedo.occluder, scene.albedo.receiver
    );
    if effects.is_empty() {
        println!("effects    (none listed)");
    }
    for effect in effects {
        println!("effect     {effect}");
    }
    if let Some(out) = export {
        println!("exported   {}", out.display());
    }
}
