//! Occluder normalisation: centre the bounding box, scale so (1 + α)·half-diagonal = 1.
//!
//! (Being written: see the module map in README.md.)
