//! Rays, segments, orthonormal frames and robust ray spawning.
//!
//! Conventions: right-handed world, z up. A [`Ray`] covers parameters
//! `t ∈ [0, t_max]`; its origin has already been offset off any surface it leaves
//! (see [`spawn`]), so no back end applies an epsilon of its own. Shadow segments
//! use a unit direction and `t_max` = the distance to the light point shortened by
//! the relative factor [`spawn::SHADOW_SEGMENT_SHRINK`].

pub mod frame;
pub mod ray;
pub mod spawn;

pub use frame::Frame;
pub use ray::Ray;
pub use spawn::{gamma, offset_ray_origin, spawn_ray, spawn_segment_to, SurfacePoint};
