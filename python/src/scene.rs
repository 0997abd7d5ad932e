//! `Scene`: a loaded scene with its back ends built on first use, Algorithm-1
//! rows, batched occlusion, renders, and the map between its mesh frame and the
//! normalised frame the queries run in ([`crate::frame`]).

use crate::frame::Frame;
use crate::parallel::{run_detached, run_in_chunks};
use crate::{bad_argument, raise};
use glam::{Mat3, Vec3};
use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use rayon::prelude::*;
use rayvis::accel::{build_backend, Backend, Tracer};
use rayvis::commands::visibility_choice::{ChosenVisibility, VisibilityChoice};
use rayvis::dataset::write::Shard;
use rayvis::dataset::{generate_rows, BLOCK_ROWS};
use rayvis::geometry::Ray;
use rayvis::render::{render, RenderOptions, ShadowBackends};
use rayvis::sampling::rng::Domain;
use rayvis::scene::SceneOverrides;
use rayvis::visibility::Visibility;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Flat `x` (`6·n` float32) and `y` (`n` uint8) of dataset rows.
type Rows<'py> = (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<u8>>);
/// Flat linear RGB (`3·H·W` float32) and `(H, W)`.
type Image<'py> = (Bound<'py, PyArray1<f32>>, (u32, u32));

/// Rays per batched occlusion call.
const BATCH: usize = 4096;

/// Load a scene file (`.toml`) with the command line's `--light-pos` and
/// `--light-radius` overrides.
#[pyfunction]
#[pyo3(signature = (path, light_pos=None, light_radius=None))]
pub fn load_scene(
    py: Python<'_>,
    path: PathBuf,
    light_pos: Option<[f32; 3]>,
    light_radius: Option<f32>,
) -> PyResult<Scene> {
    if let Some(position) = light_pos {
        if !position.iter().all(|c| c.is_finite()) {
            return Err(bad_argument(format!(
                "light_pos: components must be finite, got {position:?}"
            )));
        }
    }
    let overrides = SceneOverrides {
        light_position: light_pos.map(Vec3::from_array),
        light_radius,
    };
    let (scene, rotation) = run_detached(py, None, || {
        let scene = rayvis::scene::Scene::load(&path, &overrides)?;
        Ok((scene, occluder_rotation(&path)?))
    })?;
    Ok(Scene {
        frame: Frame::of(&scene, rotation),
        scene,
        tracers: Mutex::new(Vec::new()),
    })
}

/// The scene file's `occluder.rotation_deg` as a matrix (`None` for a bare OBJ
/// file or a scene without one). The scene loader applies it and keeps only the
/// result, so the file is read again here (it was just read and validated).
fn occluder_rotation(path: &Path) -> rayvis::Result<Option<Mat3>> {
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"))
    {
        return Ok(None);
    }
    let bytes = rayvis::scene::mesh::read_input_file(
        path,
        rayvis::support::input::SCENE_FILE_LIMIT,
        "a scene file",
    )?;
    let text = rayvis::scene::mesh::decode_text(path, &bytes)?;
    let file = rayvis::scene::format::parse_scene_text(path, text)?;
    Ok(file
        .occluder
        .rotation_deg
        .map(rayvis::scene::procedural::rotation_from_degrees))
}

/// The back end named `name` (`None`: the build's ground truth).
fn parse_backend(name: Option<&str>) -> PyResult<Backend> {
    match name {
        None => Ok(Backend::ground_truth()),
        Some("embree") => Ok(Backend::Embree),
        Some("bvh") => Ok(Backend::Bvh),
        Some("brute") => Ok(Backend::Brute),
        Some(other) => Err(bad_argument(format!(
            "backend: expected \"embree\", \"bvh\" or \"brute\", got {other:?}"
        ))),
    }
}

/// The visibility choice named `name` (`None`: the build's ground truth).
fn parse_visibility(name: Option<&str>) -> PyResult<VisibilityChoice> {
    Ok(match name {
        None => VisibilityChoice::ground_truth(),
        Some(traced @ ("embree" | "bvh" | "brute")) => {
            VisibilityChoice::Traced(parse_backend(Some(traced))?)
        }
        Some("neural") => VisibilityChoice::Neural,
        Some("hybrid") => VisibilityChoice::Hybrid,
        Some("exact") => VisibilityChoice::Exact,
        Some(other) => {
            return Err(bad_argument(format!(
                "visibility: expected \"embree\", \"bvh\", \"brute\", \"neural\", \"hybrid\" or \"exact\", got {other:?}"
            )))
        }
    })
}

/// A zeroed vector of `len` elements, or an error instead of an abort when the
/// memory is not there.
fn zeroed<T: Clone + Default>(len: usize, what: &str) -> PyResult<Vec<T>> {
    let mut values = Vec::new();
    values
        .try_reserve_exact(len)
        .map_err(|_| bad_argument(format!("{what}: cannot allocate {len} elements")))?;
    values.resize(len, T::default());
    Ok(values)
}

/// A validated, normalised scene and the back ends built for it so far.
#[pyclass(frozen, module = "rayvis._rayvis")]
pub struct Scene {
    scene: rayvis::scene::Scene,
    /// The map between the mesh frame and the normalised frame.
    frame: Frame,
    tracers: Mutex<Vec<(Backend, Arc<dyn Tracer>)>>,
}

impl Scene {
    /// The back end `backend`, built on first use (in the pool for `threads`)
    /// and then shared.
    fn tracer(
        &self,
        py: Python<'_>,
        backend: Backend,
        threads: Option<usize>,
    ) -> PyResult<Arc<dyn Tracer>> {
        if let Ok(tracers) = self.tracers.lock() {
            if let Some((_, tracer)) = tracers.iter().find(|(b, _)| *b == backend) {
                return Ok(tracer.clone());
            }
        }
        let geometry = &self.scene.geometry;
        let tracer = run_detached(py, threads, || build_backend(backend, geometry))?;
        if let Ok(mut tracers) = self.tracers.lock() {
            tracers.push((backend, tracer.clone()));
        }
        Ok(tracer)
    }

    /// Rows `start .. start + count` of the Algorithm-1 dataset for `seed`, as
    /// flat `x` (`6·count`) and `y`.
    fn rows(
        &self,
        py: Python<'_>,
        start: u64,
        count: u64,
        seed: u64,
        backend: Backend,
        threads: Option<usize>,
    ) -> PyResult<(Vec<f32>, Vec<u8>)> {
        if start.checked_add(count).is_none() {
            return Err(bad_argument("rows: start + count overflows 64 bits"));
        }
        // Refused before the allocation: overcommit would let it succeed and the
        // kernel kill the process while the rows are written.
        rayvis::train::data::check_fits_in_memory(count, "count").map_err(raise)?;
        let count = usize::try_from(count).map_err(|_| bad_argument("count: too large"))?;
        let mut x = zeroed::<f32>(count.saturating_mul(6), "x")?;
        let mut y = zeroed::<u8>(count, "y")?;
        let tracer = self.tracer(py, backend, threads)?;
        let params = self.scene.sampling;
        let block = BLOCK_ROWS as usize;
        run_in_chunks(py, threads, count, block, start, |rows| {
            // The call `rayvis sample` makes for each chunk (dataset::write);
            // every row is a function of its index, so chunks change no byte.
            generate_rows(
                &params,
                tracer.as_ref(),
                seed,
                Domain::Dataset,
                start + rows.start as u64,
                &mut x[6 * rows.start..6 * rows.end],
                &mut y[rows],
            );
            Ok(())
        })?;
        Ok((x, y))
    }
}

#[pymethods]
impl Scene {
    /// Scene name (the file stem).
    #[getter]
    fn name(&self) -> String {
        self.scene.name.clone()
    }

    /// Number of occluder triangles.
    #[getter]
    fn triangles(&self) -> usize {
        self.scene.geometry.triangle_count()
    }

    /// `(r_min, r_max)` of Algorithm 1.
    #[getter]
    fn radii(&self) -> (f32, f32) {
        (self.scene.sampling.r_min, self.scene.sampling.r_max)
    }

    /// Camera image size `(width, height)`.
    #[getter]
    fn resolution(&self) -> (u32, u32) {
        (self.scene.camera.width, self.scene.camera.height)
    }

    /// The 4 × 4 matrix from the mesh frame to the normalised frame.
    #[getter]
    fn matrix(&self) -> [[f64; 4]; 4] {
        self.frame.matrix()
    }

    /// The occluder's vertices in the normalised frame, flat `3·n` float32.
    #[getter]
    fn vertices<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        let flat = self
            .scene
            .geometry
            .positions
            .iter()
            .flat_map(|p| p.to_array());
        PyArray1::from_iter(py, flat)
    }

    /// The occluder's triangles as vertex indices, flat `3·m` uint32.
    #[getter]
    fn faces<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        let flat = self.scene.geometry.triangles.iter().flatten().copied();
        PyArray1::from_iter(py, flat)
    }

    /// The `(n, 3)` float32 `points` (or, with `direction`, vectors) mapped to
    /// the normalised frame (`to_normalised`) or back to the mesh frame: flat.
    fn transform<'py>(
        &self,
        py: Python<'py>,
        points: PyReadonlyArray2<'py, f32>,
        to_normalised: bool,
        direction: bool,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        if points.shape()[1] != 3 {
            return Err(bad_argument(format!(
                "points must have shape (n, 3), got {:?}",
                points.shape()
            )));
        }
        let frame = self.frame;
        let map = match (to_normalised, direction) {
            (true, false) => Frame::point_to_normalised,
            (true, true) => Frame::direction_to_normalised,
            (false, false) => Frame::point_to_mesh,
            (false, true) => Frame::direction_to_mesh,
        };
        let points = points.as_array();
        let flat: Vec<f32> = points
            .rows()
            .into_iter()
            .flat_map(|row| map(&frame, Vec3::new(row[0], row[1], row[2])).to_array())
            .collect();
        Ok(PyArray1::from_vec(py, flat))
    }

    /// Shard `shard = (I, K)` of the `n`-row dataset: flat `x` and `y`.
    #[pyo3(signature = (n, seed=0, shard=(0, 1), backend=None, threads=None))]
    fn sample<'py>(
        &self,
        py: Python<'py>,
        n: u64,
        seed: u64,
        shard: (u64, u64),
        backend: Option<&str>,
        threads: Option<usize>,
    ) -> PyResult<Rows<'py>> {
        if n == 0 {
            return Err(raise(rayvis::Error::input(
                "-n: the number of samples must be at least 1",
            )));
        }
        let shard = Shard::parse(&format!("{}/{}", shard.0, shard.1)).map_err(raise)?;
        let rows = shard.rows(n);
        let backend = parse_backend(backend)?;
        let (x, y) = self.rows(
            py,
            rows.start,
            rows.end - rows.start,
            seed,
            backend,
            threads,
        )?;
        Ok((PyArray1::from_vec(py, x), PyArray1::from_vec(py, y)))
    }

    /// Rows `start .. start + count` of the dataset for `seed`: flat `x` and `y`.
    #[pyo3(signature = (start, count, seed=0, backend=None, threads=None))]
    fn sample_rows<'py>(
        &self,
        py: Python<'py>,
        start: u64,
        count: u64,
        seed: u64,
        backend: Option<&str>,
        threads: Option<usize>,
    ) -> PyResult<Rows<'py>> {
        let backend = parse_backend(backend)?;
        let (x, y) = self.rows(py, start, count, seed, backend, threads)?;
        Ok((PyArray1::from_vec(py, x), PyArray1::from_vec(py, y)))
    }

    /// Occlusion of rays `origins[i] + t·directions[i]`, `0 < t ≤ t_max[i]`
    /// (`(n, 3)` float32 arrays; `t_max` an `(n,)` float32 array, or `None` for
    /// unbounded rays).
    #[pyo3(signature = (origins, directions, t_max=None, backend=None, threads=None))]
    fn occluded<'py>(
        &self,
        py: Python<'py>,
        origins: PyReadonlyArray2<'py, f32>,
        directions: PyReadonlyArray2<'py, f32>,
        t_max: Option<PyReadonlyArray1<'py, f32>>,
        backend: Option<&str>,
        threads: Option<usize>,
    ) -> PyResult<Bound<'py, PyArray1<bool>>> {
        let count = origins.shape()[0];
        if origins.shape() != [count, 3] || directions.shape() != [count, 3] {
            return Err(bad_argument(format!(
                "origins and directions must both have shape (n, 3), got {:?} and {:?}",
                origins.shape(),
                directions.shape()
            )));
        }
        if let Some(t) = &t_max {
            if t.shape() != [count] {
                return Err(bad_argument(format!(
                    "t_max must have shape ({count},), got {:?}",
                    t.shape()
                )));
            }
        }
        let origins = origins.as_array();
        let directions = directions.as_array();
        let t_max = t_max.as_ref().map(|t| t.as_array());
        let mut rays: Vec<Ray> = Vec::new();
        rays.try_reserve_exact(count)
            .map_err(|_| bad_argument(format!("rays: cannot allocate {count}")))?;
        for i in 0..count {
            let origin = Vec3::new(origins[[i, 0]], origins[[i, 1]], origins[[i, 2]]);
            let direction = Vec3::new(directions[[i, 0]], directions[[i, 1]], directions[[i, 2]]);
            let end = t_max.as_ref().map_or(f32::INFINITY, |t| t[i]);
            rays.push(Ray::with_t_max(origin, direction, end));
        }
        let tracer = self.tracer(py, parse_backend(backend)?, threads)?;
        let mut answers = zeroed::<bool>(count, "answers")?;
        run_in_chunks(py, threads, count, BATCH, 0, |chunk| {
            answers[chunk.clone()]
                .par_chunks_mut(BATCH)
                .zip(rays[chunk].par_chunks(BATCH))
                .for_each(|(out, batch)| tracer.occluded(batch, out));
            Ok(())
        })?;
        Ok(PyArray1::from_vec(py, answers))
    }

    /// The scene rendered as `rayvis render` does: linear RGB, flat `H·W·3`, and
    /// `(H, W)`.
    #[pyo3(signature = (spp=4, visibility=None, model=None, seed=0, confidence=0.1, threads=None))]
    #[allow(clippy::too_many_arguments)] // the Python signature's keywords
    fn render<'py>(
        &self,
        py: Python<'py>,
        spp: u32,
        visibility: Option<&str>,
        model: Option<PathBuf>,
        seed: u64,
        confidence: f32,
        threads: Option<usize>,
    ) -> PyResult<Image<'py>> {
        let choice = parse_visibility(visibility)?;
        let scene = &self.scene;
        let output = run_detached(py, threads, || {
            let chosen =
                ChosenVisibility::build(choice, scene, model.as_deref(), confidence, false)?;
            let shadows = ShadowBackends {
                receiver: chosen.receiver.as_ref(),
                occluder: chosen.tracer.as_ref() as &dyn Visibility,
            };
            let options = RenderOptions {
                spp,
                seed,
                ..RenderOptions::default()
            };
            render(scene, chosen.tracer.as_ref(), &shadows, &options)
        })?;
        let flat: Vec<f32> = output.rgb.iter().flatten().copied().collect();
        Ok((PyArray1::from_vec(py, flat), (output.height, output.width)))
    }
}
