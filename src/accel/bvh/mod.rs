//! Pure-Rust BVH back end on obvhs (being written).

use crate::scene::Geometry;
use crate::{Error, Result};

/// A BVH over the occluder (being written).
pub struct Bvh {
    never: std::convert::Infallible,
}

impl Bvh {
    /// Build a BVH over `geometry`.
    pub fn build(_geometry: &Geometry) -> Result<Bvh> {
        Err(Error::runtime("the BVH back end is not implemented yet"))
    }
}

impl crate::accel::Intersector for Bvh {
    fn name(&self) -> &'static str {
        "bvh"
    }
    fn intersect(&self, _ray: &crate::geometry::Ray) -> Option<crate::accel::Hit> {
        match self.never {}
    }
}

impl crate::visibility::Visibility for Bvh {
    fn name(&self) -> &str {
        "bvh"
    }
    fn occluded(&self, _segments: &[crate::geometry::Ray], _occluded: &mut [bool]) {
        match self.never {}
    }
}
