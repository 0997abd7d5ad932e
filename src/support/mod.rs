//! Bottom-layer helpers that every stage uses and that depend on nothing of the
//! crate but [`crate::Error`]: atomic output files, clean stops on signals, the
//! thread pool, the plot font.

pub mod interrupt;
pub mod output;
pub mod plot_font;
pub mod threads;
