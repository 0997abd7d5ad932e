//! `rayvis train` (being written).

use crate::{Error, Result};

/// Arguments of `rayvis train`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `rayvis train`.
pub fn run(_args: &Args) -> Result<()> {
    Err(Error::runtime("`rayvis train` is not implemented yet"))
}
