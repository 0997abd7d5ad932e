//! The one TrueType font every plot uses for its text.
//!
//! Contract: [`register_plot_font`] registers a sans-serif font with plotters once
//! per process and says whether text can be drawn; when no font is found, plots
//! are drawn without text rather than failing. It looks at `RAYVIS_FONT`, then the
//! usual DejaVu / Liberation paths (`fonts-dejavu-core`, installed by
//! `scripts/ensure-packages`), then any `.ttf` under `/usr/share/fonts`.

use std::path::Path;

/// Register a TrueType font for plot text once; false when none is found (plots
/// are then drawn without text). Looks at `RAYVIS_FONT`, then the usual DejaVu /
/// Liberation paths, then any `.ttf` under `/usr/share/fonts`.
pub fn register_plot_font() -> bool {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *REGISTERED.get_or_init(|| {
        let mut candidates: Vec<std::path::PathBuf> = Vec::new();
        if let Some(path) = std::env::var_os("RAYVIS_FONT") {
            candidates.push(path.into());
        }
        for path in [
            "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
            "/usr/share/fonts/TTF/DejaVuSans.ttf",
            "/usr/share/fonts/dejavu/DejaVuSans.ttf",
            "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
        ] {
            candidates.push(path.into());
        }
        candidates.extend(find_ttf(Path::new("/usr/share/fonts"), 3));
        for path in candidates {
            if let Ok(bytes) = std::fs::read(&path) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font(
                    "sans-serif",
                    plotters::style::FontStyle::Normal,
                    bytes,
                )
                .is_ok()
                {
                    return true;
                }
            }
        }
        false
    })
}

fn find_ttf(dir: &Path, depth: u32) -> Vec<std::path::PathBuf> {
    let mut found = Vec::new();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_dir() && depth > 0 {
                found.extend(find_ttf(&path, depth - 1));
            } else if path
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("ttf"))
            {
                found.push(path);
            }
        }
    }
    found.sort();
    found
}
