//! Embree 3 back end: bindgen bindings and a safe RAII wrapper (being written).

use crate::scene::Geometry;
use crate::{Error, Result};

/// A committed Embree scene over the occluder (being written).
pub struct Embree {
    never: std::convert::Infallible,
}

impl Embree {
    /// Build and commit a robust (watertight) Embree scene over `geometry`.
    pub fn build(_geometry: &Geometry) -> Result<Embree> {
        Err(Error::runtime("the Embree back end is not implemented yet"))
    }
}

impl crate::accel::Intersector for Embree {
    fn name(&self) -> &'static str {
        "embree"
    }
    fn intersect(&self, _ray: &crate::geometry::Ray) -> Option<crate::accel::Hit> {
        match self.never {}
    }
}

impl crate::visibility::Visibility for Embree {
    fn name(&self) -> &str {
        "embree"
    }
    fn occluded(&self, _segments: &[crate::geometry::Ray], _occluded: &mut [bool]) {
        match self.never {}
    }
}
