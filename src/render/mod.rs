//! Direct-illumination renderer: camera, film, lights, Lambertian shading, the
//! effect plan and the integrator.

pub mod camera;
pub mod effects;
