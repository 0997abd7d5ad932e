//! Bottom-layer helpers that every stage uses and that depend on nothing of the
//! crate but [`crate::Error`]: bounded reads of the user's files, atomic output
//! files, their partials, the no-clobber rule and the locks that tell live
//! writers from dead ones, clean stops on signals, the thread pool, progress
//! bars, the keyed random streams, the plot font, the one chart builder, the one
//! PNG writer, a cache prefetch hint and the one switch between vector
//! instruction sets.

pub mod chart;
pub mod clobber;
pub mod input;
pub mod interrupt;
pub mod isa;
pub mod lock;
pub mod output;
pub mod partial;
pub mod plot_font;
pub mod png;
pub mod prefetch;
pub mod progress;
pub mod rng;
pub mod rounds;
pub mod threads;
