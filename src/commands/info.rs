//! `rayvis info` (being written).

use crate::{Error, Result};

/// Arguments of `rayvis info`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `rayvis info`.
pub fn run(_args: &Args) -> Result<()> {
    Err(Error::runtime("`rayvis info` is not implemented yet"))
}
