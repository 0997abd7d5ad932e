//! Brute-force back end: every ray against every primitive, O(n) per ray.
//!
//! Slow and obviously correct; tests compare the BVH and Embree against it. It uses
//! the same primitive tests as the BVH ([`super::primitives`]).

use super::primitives::{intersect_sphere, intersect_triangle};
use super::{Hit, Intersector};
use crate::geometry::Ray;
use crate::scene::Geometry;
use crate::visibility::Visibility;

/// Brute-force intersector and visibility over a copy of the geometry.
#[derive(Clone, Debug)]
pub struct BruteForce {
    geometry: Geometry,
}

impl BruteForce {
    /// Take a copy of the geometry.
    pub fn new(geometry: &Geometry) -> Self {
        BruteForce {
            geometry: geometry.clone(),
        }
    }
}

impl Intersector for BruteForce {
    fn intersect(&self, ray: &Ray) -> Option<Hit> {
        if !ray.is_valid() {
            return None;
        }
        let mut best: Option<Hit> = None;
        let mut ray = *ray;
        for index in 0..self.geometry.triangles.len() {
            let [v0, v1, v2] = self.geometry.triangle(index);
            if let Some(hit) = intersect_triangle(&ray, v0, v1, v2) {
                ray.t_max = hit.t;
                best = Some(Hit {
                    t: hit.t,
                    primitive: index as u32,
                    u: hit.u,
                    v: hit.v,
                });
            }
        }
        let offset = self.geometry.triangles.len();
        for (index, sphere) in self.geometry.spheres.iter().enumerate() {
            if let Some(t) = intersect_sphere(&ray, sphere.center, sphere.radius) {
                ray.t_max = t;
                best = Some(Hit {
                    t,
                    primitive: (offset + index) as u32,
                    u: 0.0,
                    v: 0.0,
                });
            }
        }
        best
    }
}

impl Visibility for BruteForce {
    fn name(&self) -> &str {
        "brute"
    }

    fn traces_geometry(&self) -> bool {
        true
    }

    fn occluded(&self, segments: &[Ray], occluded: &mut [bool]) {
        assert_eq!(segments.len(), occluded.len(), "one answer per segment");
        for (segment, answer) in segments.iter().zip(occluded.iter_mut()) {
            *answer = segment.is_valid() && self.intersect(segment).is_some();
        }
    }
}
