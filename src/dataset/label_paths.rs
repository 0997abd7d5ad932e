//! Embree's occlusion paths timed on the rays a dataset labels, so that the
//! dataset's rate can be set against the fastest of them (`rayvis bench`,
//! `samples_over_fastest`).
//!
//! Contract: [`LabelPaths::pass`] times one pass of one path over the same rays,
//! issued the way the dataset issues them — columns of [`CHUNK`] rays inside
//! pieces of [`BLOCK_ROWS`], the pieces spread over the current rayon pool —
//! except `rtcOccluded1M`, which takes the rays as structures (its only form).
//! [`LabelPaths::new`] checks first that every path gives the same answers. The
//! caller times the passes side by side ([`crate::support::rounds`]). The dataset
//! labels through Embree's default path in column form, `rtcOccludedNp`
//! (docs/bvh.md has the figures).

use crate::accel::embree::{Embree, EmbreeOptions, QueryPath};
use crate::dataset::generate::BLOCK_ROWS;
use crate::geometry::Ray;
use crate::sampling::algorithm1::CHUNK;
use crate::scene::Geometry;
use crate::Result;
use rayon::prelude::*;
use std::time::Instant;

/// How a path takes its rays.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Form {
    /// The sampler's six columns, [`CHUNK`] rays a call.
    Columns,
    /// Ray structures, [`BLOCK_ROWS`] a call.
    Rays,
}

/// Every path, by Embree entry point, in the order they are listed.
const PATHS: [(&str, Form, QueryPath); 5] = [
    ("rtcOccluded1", Form::Columns, QueryPath::Single),
    ("rtcOccluded8", Form::Columns, QueryPath::Packet8),
    ("rtcOccluded16", Form::Columns, QueryPath::Packet16),
    ("rtcOccludedNp", Form::Columns, QueryPath::Stream),
    ("rtcOccluded1M", Form::Rays, QueryPath::Stream),
];

/// One robust Embree scene and the rays in both forms, ready to time each path.
pub struct LabelPaths<'a> {
    embree: Embree,
    rays: &'a [Ray],
    columns: [Vec<f32>; 6],
}

impl<'a> LabelPaths<'a> {
    /// The scene of `geometry` over `rays`. Errors when Embree cannot build the
    /// scene, or when two paths disagree on an answer (a path that disagreed
    /// would be another ground truth, not a faster one).
    pub fn new(geometry: &Geometry, rays: &'a [Ray]) -> Result<LabelPaths<'a>> {
        let paths = LabelPaths {
            embree: Embree::build_with(geometry, EmbreeOptions::default())?,
            rays,
            columns: columns_of(rays),
        };
        let reference = paths.answers(PATHS.len() - 1);
        for (index, (name, _, _)) in PATHS.iter().enumerate().take(PATHS.len() - 1) {
            let answers = paths.answers(index);
            if let Some(ray) = answers.iter().zip(&reference).position(|(a, b)| a != b) {
                return Err(crate::Error::runtime(format!(
                    "Embree's {name} path disagrees with rtcOccluded1M on ray {ray}"
                )));
            }
        }
        Ok(paths)
    }

    /// The paths' names (Embree entry points), in the order of [`Self::pass`].
    pub fn names() -> [&'static str; 5] {
        PATHS.map(|(name, _, _)| name)
    }

    /// Seconds of one pass of path `index` over every ray, on the current pool.
    pub fn pass(&self, index: usize) -> f64 {
        let started = Instant::now();
        std::hint::black_box(self.answers(index));
        started.elapsed().as_secs_f64()
    }

    /// The answers of path `index` (module docs: issued as the dataset issues them).
    fn answers(&self, index: usize) -> Vec<bool> {
        let (_, form, path) = PATHS[index];
        let piece = BLOCK_ROWS as usize;
        let mut answers = vec![false; self.rays.len()];
        answers
            .par_chunks_mut(piece)
            .enumerate()
            .for_each(|(block, out)| {
                let start = block * piece;
                match form {
                    Form::Rays => self.embree.occluded_through(
                        path,
                        &self.rays[start..start + out.len()],
                        out,
                    ),
                    Form::Columns => {
                        for (offset, chunk) in out.chunks_mut(CHUNK).enumerate() {
                            let from = start + offset * CHUNK;
                            let view =
                                std::array::from_fn(|c| &self.columns[c][from..from + chunk.len()]);
                            self.embree.occluded_columns_through(path, view, chunk);
                        }
                    }
                }
            });
        answers
    }
}

/// The rays as six columns: origin x, y, z, direction x, y, z.
fn columns_of(rays: &[Ray]) -> [Vec<f32>; 6] {
    std::array::from_fn(|c| {
        rays.iter()
            .map(|ray| match c {
                0..=2 => ray.origin[c],
                _ => ray.direction[c - 3],
            })
            .collect()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::crosscheck::algorithm1_rays;
    use crate::scene::Scene;
    use crate::visibility::Visibility;

    #[test]
    fn every_path_gives_the_answers_of_single_rays_and_is_timed() {
        let scene = Scene::load(
            std::path::Path::new("scenes/bunny.toml"),
            &Default::default(),
        )
        .unwrap();
        let rays = algorithm1_rays(&scene.sampling, 5, 10_000);
        let mut expected = vec![false; rays.len()];
        Embree::build(&scene.geometry)
            .unwrap()
            .with_query_path(QueryPath::Single)
            .occluded(&rays, &mut expected);
        let paths = LabelPaths::new(&scene.geometry, &rays).unwrap();
        for (index, name) in LabelPaths::names().iter().enumerate() {
            assert_eq!(paths.answers(index), expected, "{name}");
            assert!(paths.pass(index) > 0.0, "{name}");
        }
        let hits = expected.iter().filter(|&&hit| hit).count();
        assert!(hits > 500 && hits < 9_500, "{hits}: a mixed set");
        let mut names = LabelPaths::names();
        names.sort_unstable();
        names
            .windows(2)
            .for_each(|pair| assert_ne!(pair[0], pair[1]));
    }

    #[test]
    fn the_default_column_path_answers_as_single_rays() {
        let scene = Scene::load(
            std::path::Path::new("scenes/bunny.toml"),
            &Default::default(),
        )
        .unwrap();
        let rays = algorithm1_rays(&scene.sampling, 6, 20_000);
        let columns = columns_of(&rays);
        let view = std::array::from_fn(|c| columns[c].as_slice());
        let mut labels = vec![false; rays.len()];
        Embree::build(&scene.geometry)
            .unwrap()
            .occluded_columns(view, &mut labels);
        let mut expected = vec![false; rays.len()];
        let single = Embree::build(&scene.geometry)
            .unwrap()
            .with_query_path(QueryPath::Single);
        single.occluded(&rays, &mut expected);
        assert_eq!(labels, expected);
        assert!(labels.iter().any(|&hit| hit) && labels.iter().any(|&hit| !hit));
    }
}
