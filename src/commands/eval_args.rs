//! The evaluation arguments `rayvis eval` and `rayvis frontier` share, and the
//! [`EvalSettings`] they ask for: defaults from [`EvalSettings::standard`],
//! `--quick` for [`EvalSettings::tiny`], every τ checked before any work.

use crate::eval::settings::EvalSettings;

/// The most `--rays` an evaluation draws (2²⁶: their rows and labels take
/// about 2 GiB).
pub const MAX_RAYS: usize = 1 << 26;
use crate::visibility::hybrid::validate_confidence;
use crate::{Error, Result};

/// `--confidence`, `--rays`, `--size`, `--quick`, `--seed`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// Hybrid confidences τ ∈ [0, 0.5] to sweep; the first is the headline `hybrid` entry.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, default_values_t = EvalSettings::standard().confidences)]
    pub confidence: Vec<f32>,
    /// Fresh Algorithm-1 rays (per model) for per-ray accuracy.
    #[arg(long, default_value_t = EvalSettings::standard().per_ray_count)]
    pub rays: usize,
    /// Render size WxH (default: the scene camera's).
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// A small, fast evaluation (smoke checks).
    #[arg(long)]
    pub quick: bool,
    /// Seed of every random stream.
    #[arg(long, default_value_t = EvalSettings::standard().seed)]
    pub seed: u64,
}

impl EvalArgs {
    /// The settings these arguments ask for (an input error for a bad τ or none).
    pub fn settings(&self) -> Result<EvalSettings> {
        for &tau in &self.confidence {
            validate_confidence(tau)?;
        }
        if self.confidence.is_empty() {
            return Err(Error::input("--confidence: give at least one τ"));
        }
        let mut settings = if self.quick {
            EvalSettings::tiny()
        } else {
            EvalSettings::standard()
        };
        settings.seed = self.seed;
        settings.confidences = self.confidence.clone();
        if self.rays > MAX_RAYS {
            return Err(Error::input(format!(
                "--rays must be at most {MAX_RAYS} (the limit), got {}",
                self.rays
            )));
        }
        if !self.quick {
            settings.per_ray_count = self.rays;
        }
        if self.size.is_some() {
            settings.image_size = self.size;
        }
        settings.command_line = std::env::args().collect::<Vec<_>>().join(" ");
        Ok(settings)
    }
}

/// Parse `WxH`.
pub fn parse_size(text: &str) -> std::result::Result<(u32, u32), String> {
    let (w, h) = text
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WxH, got {text:?}"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|_| format!("{w:?} is not a width"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|_| format!("{h:?} is not a height"))?;
    if w == 0 || h == 0 || w > 4096 || h > 4096 {
        return Err(format!("size must be within 1x1 … 4096x4096, got {text}"));
    }
    Ok((w, h))
}
