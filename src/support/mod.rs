//! Bottom-layer helpers that every stage uses and that depend on nothing of the
//! crate but [`crate::Error`]: atomic output files, clean stops on signals, the
//! thread pool, progress bars, the plot font, the one chart builder, the one PNG
//! writer, a cache prefetch hint and the one switch between vector instruction
//! sets.

pub mod chart;
pub mod interrupt;
pub mod isa;
pub mod output;
pub mod plot_font;
pub mod png;
pub mod prefetch;
pub mod progress;
pub mod threads;
