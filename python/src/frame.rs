//! The two frames of a scene's occluder: the *mesh frame*, the coordinates the
//! scene file gives it (an OBJ file's own coordinates, or a procedural shape's),
//! and the *normalised frame* every query, dataset and model works in.
//!
//! Contract: a mesh-frame point `p` maps to `s · (R·p − c)`, where `R` is the
//! scene's `occluder.rotation_deg` rotation (the identity without one), `c` the
//! centre of the rotated occluder's bounding box and `s = 1 / ((1 + α) ·
//! half-diagonal)` ([`rayvis::scene::normalise`]); a direction maps to `s·R·d`,
//! so that `p + t·d` maps to `p' + t·d'` with the same `t`. [`Frame::point_to_normalised`]
//! rounds as the scene loader does (the rotation in f32, the rest in f64, one
//! rounding to f32), so an OBJ file's vertices map to the scene's normalised
//! vertices bit for bit; the inverse maps are computed in f64 and rounded once.

use glam::{DMat3, DVec3, Mat3, Vec3};
use rayvis::scene::Scene;

/// The map between a scene's mesh frame and its normalised frame.
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    /// `occluder.rotation_deg` as a matrix, when the scene file gives one.
    rotation: Option<Mat3>,
    /// Centre of the rotated occluder's bounding box (mesh units).
    center: DVec3,
    /// Uniform scale `s`.
    scale: f64,
}

impl Frame {
    /// The frame of `scene`, whose occluder was rotated by `rotation` before it
    /// was normalised.
    pub fn of(scene: &Scene, rotation: Option<Mat3>) -> Frame {
        let normalisation = &scene.normalisation;
        let bounds = normalisation.source_bounds;
        let (min, max) = (bounds.min.as_dvec3(), bounds.max.as_dvec3());
        // The loader's own arithmetic (scene::normalise), so the rounding agrees.
        let half_diagonal = 0.5 * (max - min).length();
        Frame {
            rotation,
            center: 0.5 * (min + max),
            scale: 1.0 / ((1.0 + normalisation.alpha as f64) * half_diagonal),
        }
    }

    /// `R` in f64 (the identity without a rotation).
    fn linear(&self) -> DMat3 {
        self.rotation.map_or(DMat3::IDENTITY, |r| r.as_dmat3())
    }

    /// A mesh-frame point in the normalised frame.
    pub fn point_to_normalised(&self, point: Vec3) -> Vec3 {
        let rotated = self.rotation.map_or(point, |r| r * point);
        ((rotated.as_dvec3() - self.center) * self.scale).as_vec3()
    }

    /// A mesh-frame direction in the normalised frame (`s·R·d`: the ray
    /// parameter `t` is unchanged).
    pub fn direction_to_normalised(&self, direction: Vec3) -> Vec3 {
        (self.linear() * direction.as_dvec3() * self.scale).as_vec3()
    }

    /// A normalised-frame point in the mesh frame: `R⁻¹·(p/s + c)`.
    pub fn point_to_mesh(&self, point: Vec3) -> Vec3 {
        (self.linear().inverse() * (point.as_dvec3() / self.scale + self.center)).as_vec3()
    }

    /// A normalised-frame direction in the mesh frame (`R⁻¹·d / s`).
    pub fn direction_to_mesh(&self, direction: Vec3) -> Vec3 {
        (self.linear().inverse() * direction.as_dvec3() / self.scale).as_vec3()
    }

    /// The 4 × 4 matrix of the map from the mesh frame to the normalised frame
    /// (row major, acting on column vectors `(x, y, z, 1)`).
    pub fn matrix(&self) -> [[f64; 4]; 4] {
        let linear = self.linear() * self.scale;
        let translation = -(self.center * self.scale);
        let mut rows = [[0.0; 4]; 4];
        for (i, row) in rows.iter_mut().take(3).enumerate() {
            let r = linear.row(i);
            *row = [r.x, r.y, r.z, translation[i]];
        }
        rows[3][3] = 1.0;
        rows
    }
}
