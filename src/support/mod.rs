//! Bottom-layer helpers that every stage uses and that depend on nothing of the
//! crate but [`crate::Error`]: atomic output files, the thread pool, the plot font.

pub mod output;
pub mod plot_font;
pub mod threads;
