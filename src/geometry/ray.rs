//! The ray type shared by every back end.

use glam::Vec3;

/// A ray `origin + t · direction` for `t ∈ [0, t_max]`.
///
/// `direction` need not be unit length for closest-hit queries, but every shadow
/// segment and every Algorithm-1 ray uses a unit direction so that `t` is a
/// distance. `t_max = f32::INFINITY` means an unbounded ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Start point (already offset from the surface it leaves, if any).
    pub origin: Vec3,
    /// Direction of travel.
    pub direction: Vec3,
    /// Largest parameter that counts as a hit.
    pub t_max: f32,
}

impl Ray {
    /// Floats per *ray row*, the layout of dataset rows, network inputs and the
    /// sampler's columns: `origin.x, origin.y, origin.z, direction.x, direction.y,
    /// direction.z` (the thesis's `(p, ω)`).
    pub const ROW: usize = 6;

    /// This ray as a row of [`Ray::ROW`] floats (its `t_max` is not part of it).
    pub fn row(&self) -> [f32; Ray::ROW] {
        let (o, d) = (self.origin, self.direction);
        [o.x, o.y, o.z, d.x, d.y, d.z]
    }

    /// An unbounded ray.
    pub fn new(origin: Vec3, direction: Vec3) -> Self {
        Ray {
            origin,
            direction,
            t_max: f32::INFINITY,
        }
    }

    /// A ray limited to `t ≤ t_max`.
    pub fn with_t_max(origin: Vec3, direction: Vec3, t_max: f32) -> Self {
        Ray {
            origin,
            direction,
            t_max,
        }
    }

    /// The point at parameter `t`.
    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + t * self.direction
    }

    /// True when every component is finite, the direction is non-zero and
    /// `t_max ≥ 0` (`t_max` may be `+∞`). Back ends answer "no hit" for any
    /// other ray instead of tracing it.
    pub fn is_valid(&self) -> bool {
        self.origin.is_finite()
            && self.direction.is_finite()
            && self.direction != Vec3::ZERO
            && !self.t_max.is_nan()
            && self.t_max >= 0.0
    }
}
