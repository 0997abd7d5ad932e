//! `rayvis demo` (being written).

use crate::{Error, Result};

/// Arguments of `rayvis demo`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `rayvis demo`.
pub fn run(_args: &Args) -> Result<()> {
    Err(Error::runtime("`rayvis demo` is not implemented yet"))
}
