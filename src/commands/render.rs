//! `rayvis render` (being written).

use crate::{Error, Result};

/// Arguments of `rayvis render`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `rayvis render`.
pub fn run(_args: &Args) -> Result<()> {
    Err(Error::runtime("`rayvis render` is not implemented yet"))
}
