//! Orthonormal frames built from one vector (Duff et al. 2017, "Building an
//! Orthonormal Basis, Revisited"), branch-free and stable for any unit `z`.

use glam::Vec3;

/// An orthonormal basis `(x, y, z)`; `z` is the vector it was built around.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// First tangent.
    pub x: Vec3,
    /// Second tangent.
    pub y: Vec3,
    /// The axis the frame was built around.
    pub z: Vec3,
}

impl Frame {
    /// The frame whose `z` axis is the unit vector `z` (inlined into the
    /// samplers' vector loops).
    #[inline(always)]
    pub fn from_z(z: Vec3) -> Self {
        // Duff et al. 2017, listing 3: copysign keeps it continuous except at z.z = 0.
        let sign = 1.0f32.copysign(z.z);
        let a = -1.0 / (sign + z.z);
        let b = z.x * z.y * a;
        let x = Vec3::new(1.0 + sign * z.x * z.x * a, sign * b, -sign * z.x);
        let y = Vec3::new(b, sign + z.y * z.y * a, -z.y);
        Frame { x, y, z }
    }

    /// Local coordinates → world coordinates.
    #[inline(always)]
    pub fn to_world(&self, local: Vec3) -> Vec3 {
        local.x * self.x + local.y * self.y + local.z * self.z
    }

    /// World coordinates → local coordinates.
    pub fn to_local(&self, world: Vec3) -> Vec3 {
        Vec3::new(world.dot(self.x), world.dot(self.y), world.dot(self.z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_orthonormal_for_awkward_axes() {
        let axes = [
            Vec3::Z,
            -Vec3::Z,
            Vec3::X,
            Vec3::new(0.0, 0.0, -0.0),
            Vec3::new(1e-8, -1e-8, -1.0).normalize(),
            Vec3::new(0.3, -0.4, 0.866).normalize(),
        ];
        for z in axes {
            let z = if z.length() == 0.0 { Vec3::Z } else { z };
            let f = Frame::from_z(z);
            for (a, b) in [(f.x, f.y), (f.y, f.z), (f.x, f.z)] {
                assert!(a.dot(b).abs() < 1e-5, "{z:?}");
            }
            for v in [f.x, f.y, f.z] {
                assert!((v.length() - 1.0).abs() < 1e-5, "{z:?}");
            }
            let v = Vec3::new(0.2, -0.7, 0.5);
            assert!((f.to_world(f.to_local(v)) - v).length() < 1e-5);
        }
    }
}
