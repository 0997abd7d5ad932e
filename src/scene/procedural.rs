//! Procedural meshes (tessellated torus and sphere) generated from scene parameters.
//!
//! (Being written: see the module map in README.md.)
