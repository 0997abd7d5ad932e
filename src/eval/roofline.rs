//! The analytic roofline of a model's network query: the arithmetic and the
//! memory one query needs, counted from the model's shape, and the cache level
//! its tables and weights fit in.
//!
//! Contract, per query (one network input row), for dense layers `inₗ → outₗ`
//! and a grid of `L` levels × `F` features sampled at `P` points (none without
//! a grid):
//! - multiply-adds: `inₗ · outₗ` per dense layer (the product; the bias and the
//!   ReLU are `outₗ` adds and maxima, not counted), and `P · L · 8 · F` for the
//!   grid's interpolation (each of a cell's 8 corners: weight × entry, added);
//!   the trilinear weights are `P · L · 8 · 2` further multiplies
//!   (`corner_weight_multiplies`); the chord and the Fourier octaves (a few tens
//!   of operations per query) are not counted;
//! - table reads: `P · L · 8` entries, `P · L · 8 · F · 4` bytes (f32), scattered;
//! - footprints: the table's `Σₗ entriesₗ · F · 4` bytes (per level too), the
//!   folded dense layers' `Σₗ (inₗ · outₗ + outₗ) · 4` bytes;
//! - `fits_in`: the smallest data cache of one core at least as large as the
//!   footprint (`"memory"` past the last level), from [`CacheHierarchy`];
//! - `compute_bound_cycles`: the multiply-adds over [`FMA_PER_CYCLE`], the
//!   arithmetic's floor on one core (memory waits come on top).

use crate::nn::encoding::GridSpec;
use crate::nn::model::{LayerShape, Model};
use serde::Serialize;
use std::path::Path;

/// Bytes of one stored float (the tables and weights are f32).
pub const FLOAT_BYTES: u64 = 4;

/// f32 fused multiply-adds one core retires per cycle at peak: two FMA pipes of
/// eight lanes (AVX2 on Zen 3 and 4; Zen 4's AVX-512 splits its 16 lanes over
/// two cycles). The divisor of `compute_bound_cycles`.
pub const FMA_PER_CYCLE: u64 = 16;

/// Corners of a grid cell.
const CORNERS: u64 = 8;

/// One data (or unified) cache of a core.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct CacheLevel {
    /// `L1`, `L2`, `L3`, …
    pub name: String,
    /// Its size in bytes.
    pub bytes: u64,
}

/// The data caches of a core, smallest first, and where the sizes came from.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct CacheHierarchy {
    /// The levels, L1 first (instruction caches left out).
    pub levels: Vec<CacheLevel>,
    /// `"sysfs"` (read from `/sys/devices/system/cpu/cpu0/cache`) or
    /// `"assumed"` ([`CacheHierarchy::assumed`], when sysfs has none).
    pub source: &'static str,
}

impl CacheHierarchy {
    /// This machine's caches from sysfs, or [`CacheHierarchy::assumed`].
    pub fn detect() -> CacheHierarchy {
        Self::from_sysfs(Path::new("/sys/devices/system/cpu/cpu0/cache"))
            .unwrap_or_else(Self::assumed)
    }

    /// The fallback: 32 KiB L1d, 1 MiB L2, 32 MiB L3 (an AMD EPYC core of this
    /// project's machine).
    pub fn assumed() -> CacheHierarchy {
        let level = |name: &str, kib: u64| CacheLevel {
            name: name.to_string(),
            bytes: kib << 10,
        };
        CacheHierarchy {
            levels: vec![level("L1", 32), level("L2", 1024), level("L3", 32 << 10)],
            source: "assumed",
        }
    }

    /// The data and unified caches under `directory` (`index*/level`, `type`,
    /// `size` as sysfs writes them, e.g. `32K`); `None` when there are none.
    pub fn from_sysfs(directory: &Path) -> Option<CacheHierarchy> {
        let mut levels = Vec::new();
        for entry in std::fs::read_dir(directory).ok()?.flatten() {
            let path = entry.path();
            let read = |name: &str| std::fs::read_to_string(path.join(name)).ok();
            let (Some(level), Some(kind), Some(size)) = (read("level"), read("type"), read("size"))
            else {
                continue;
            };
            if kind.trim() == "Instruction" {
                continue;
            }
            let (Ok(level), Some(bytes)) = (level.trim().parse::<u32>(), parse_size(&size)) else {
                continue;
            };
            levels.push((level, bytes));
        }
        levels.sort();
        levels.dedup_by_key(|(level, _)| *level);
        (!levels.is_empty()).then(|| CacheHierarchy {
            levels: levels
                .into_iter()
                .map(|(level, bytes)| CacheLevel {
                    name: format!("L{level}"),
                    bytes,
                })
                .collect(),
            source: "sysfs",
        })
    }

    /// The smallest level that holds `bytes`, or `"memory"`.
    pub fn fits_in(&self, bytes: u64) -> String {
        self.levels
            .iter()
            .find(|level| level.bytes >= bytes)
            .map_or("memory".to_string(), |level| level.name.clone())
    }
}

/// A sysfs cache size (`32K`, `1024K`, `32M`, or plain bytes) in bytes.
fn parse_size(text: &str) -> Option<u64> {
    let text = text.trim();
    let (digits, scale) = match text.chars().last()? {
        'K' | 'k' => (&text[..text.len() - 1], 1u64 << 10),
        'M' | 'm' => (&text[..text.len() - 1], 1 << 20),
        'G' | 'g' => (&text[..text.len() - 1], 1 << 30),
        _ => (text, 1),
    };
    digits.parse::<u64>().ok().map(|value| value * scale)
}

/// One level of a grid's table.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct TableLevel {
    /// Cells per axis.
    pub resolution: u32,
    /// Entries stored.
    pub entries: u64,
    /// Whether its vertices are hashed.
    pub hashed: bool,
    /// Its bytes (`entries · F · 4`).
    pub bytes: u64,
    /// The smallest cache that holds it alone.
    pub fits_in: String,
}

/// What one query reads of a grid's table, and the table's footprint.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct TableTraffic {
    /// Points sampled per query `P`.
    pub points: u64,
    /// Levels `L`.
    pub levels: u64,
    /// Features per entry `F`.
    pub features: u64,
    /// Entries gathered per query, `P · L · 8`.
    pub entries_per_query: u64,
    /// Bytes gathered per query, `P · L · 8 · F · 4`.
    pub bytes_per_query: u64,
    /// The whole table's bytes.
    pub table_bytes: u64,
    /// The smallest cache that holds the whole table.
    pub fits_in: String,
    /// Each level, coarsest first.
    pub per_level: Vec<TableLevel>,
}

/// Multiply-adds of one query.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct MultiplyAdds {
    /// Each dense layer's `in · out`, the output layer last.
    pub per_layer: Vec<u64>,
    /// The grid's interpolation, `P · L · 8 · F` (0 without a grid).
    pub interpolation: u64,
    /// The trilinear weights' multiplies, `P · L · 8 · 2` (not in `total`).
    pub corner_weight_multiplies: u64,
    /// `Σ per_layer + interpolation`.
    pub total: u64,
}

/// The analytic roofline of one model's query (module docs).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Roofline {
    /// Multiply-adds per query.
    pub multiply_adds: MultiplyAdds,
    /// The grid's reads and footprint (`null` without a grid).
    pub table: Option<TableTraffic>,
    /// Bytes of the folded dense weights and biases.
    pub weight_bytes: u64,
    /// The smallest cache that holds the weights.
    pub weights_fit_in: String,
    /// Table and weights together.
    pub working_set_bytes: u64,
    /// The smallest cache that holds table and weights together.
    pub working_set_fits_in: String,
    /// `multiply_adds.total / FMA_PER_CYCLE`: the arithmetic's floor in cycles.
    pub compute_bound_cycles: f64,
    /// The caches the `fits_in` fields refer to.
    pub caches: CacheHierarchy,
}

/// The roofline of `model` against `caches`.
pub fn roofline(model: &Model, caches: &CacheHierarchy) -> Roofline {
    roofline_of(
        &model.layer_shapes(),
        model.encoding().grid.as_ref(),
        caches,
    )
}

/// The roofline of dense `layers` after an encoding with `grid` (module docs).
pub fn roofline_of(
    layers: &[LayerShape],
    grid: Option<&GridSpec>,
    caches: &CacheHierarchy,
) -> Roofline {
    let per_layer: Vec<u64> = layers
        .iter()
        .map(|layer| (layer.inputs * layer.outputs) as u64)
        .collect();
    let table = grid.map(|grid| table_traffic(grid, caches));
    // P·L·8 corners, each F multiply-adds, and 2 multiplies for its weight.
    let corners = table.as_ref().map_or(0, |t| t.points * t.levels * CORNERS);
    let features = table.as_ref().map_or(0, |t| t.features);
    let interpolation = corners * features;
    let total = per_layer.iter().sum::<u64>() + interpolation;
    let weight_bytes = FLOAT_BYTES
        * layers
            .iter()
            .map(|layer| (layer.inputs * layer.outputs + layer.outputs) as u64)
            .sum::<u64>();
    let working_set_bytes = weight_bytes + table.as_ref().map_or(0, |t| t.table_bytes);
    Roofline {
        multiply_adds: MultiplyAdds {
            per_layer,
            interpolation,
            corner_weight_multiplies: corners * 2,
            total,
        },
        table,
        weight_bytes,
        weights_fit_in: caches.fits_in(weight_bytes),
        working_set_bytes,
        working_set_fits_in: caches.fits_in(working_set_bytes),
        compute_bound_cycles: total as f64 / FMA_PER_CYCLE as f64,
        caches: caches.clone(),
    }
}

/// What a query reads of `grid`'s table, and the table's footprint.
fn table_traffic(grid: &GridSpec, caches: &CacheHierarchy) -> TableTraffic {
    let (points, levels, features) = (grid.points as u64, grid.levels as u64, grid.features as u64);
    let per_level: Vec<TableLevel> = grid
        .level_layout()
        .iter()
        .map(|level| {
            let bytes = level.entries as u64 * features * FLOAT_BYTES;
            TableLevel {
                resolution: level.resolution,
                entries: level.entries as u64,
                hashed: level.hashed,
                bytes,
                fits_in: caches.fits_in(bytes),
            }
        })
        .collect();
    let table_bytes = per_level.iter().map(|level| level.bytes).sum();
    let entries_per_query = points * levels * CORNERS;
    TableTraffic {
        points,
        levels,
        features,
        entries_per_query,
        bytes_per_query: entries_per_query * features * FLOAT_BYTES,
        table_bytes,
        fits_in: caches.fits_in(table_bytes),
        per_level,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::file::ModelMetadata;
    use crate::nn::network::Network;
    use crate::nn::preset::{Preset, PresetName};

    fn model(name: PresetName) -> Model {
        let preset = Preset::builtin(name);
        let network = Network::new(preset.architecture(), preset.encoding, 1).unwrap();
        Model::from_network(&network, ModelMetadata::untrained(&network))
    }

    #[test]
    fn fast_counts_match_the_hand_computed_closed_form() {
        // fast: chord (6) + 4 Fourier octaves → 6·(1 + 2·4) = 54 inputs; 54 → 32 → 32 → 1.
        let roofline = roofline(&model(PresetName::Fast), &CacheHierarchy::assumed());
        assert_eq!(roofline.multiply_adds.per_layer, vec![54 * 32, 32 * 32, 32]);
        assert_eq!(roofline.multiply_adds.interpolation, 0);
        assert_eq!(roofline.multiply_adds.total, 1728 + 1024 + 32);
        assert!(roofline.table.is_none());
        // (54·32 + 32) + (32·32 + 32) + (32 + 1) = 2849 floats.
        assert_eq!(roofline.weight_bytes, 2849 * 4);
        assert_eq!(roofline.weights_fit_in, "L1");
        assert_eq!(roofline.compute_bound_cycles, 2784.0 / 16.0);
    }

    #[test]
    fn accurate_counts_match_the_hand_computed_closed_form() {
        // accurate: chord (6) + grid 4 points × 8 levels × 2 features = 70 inputs;
        // 70 → 64 → 64 → 1.
        let roofline = roofline(&model(PresetName::Accurate), &CacheHierarchy::assumed());
        assert_eq!(roofline.multiply_adds.per_layer, vec![4480, 4096, 64]);
        // 4 points × 8 levels × 8 corners × 2 features.
        assert_eq!(roofline.multiply_adds.interpolation, 512);
        assert_eq!(roofline.multiply_adds.corner_weight_multiplies, 512);
        assert_eq!(roofline.multiply_adds.total, 4480 + 4096 + 64 + 512);
        let table = roofline.table.as_ref().unwrap();
        assert_eq!(table.entries_per_query, 256);
        assert_eq!(table.bytes_per_query, 256 * 2 * 4);
        // N_l = ⌊4 · 1.6ˡ⌋ = 4, 6, 10, 16, 26, 41, 67, 107; (N + 1)³ = 125, 343,
        // 1331, 4913, 19683 dense, then 74088, 314432 and 1259712 > 2¹⁶: hashed
        // into 65536 each.
        let resolutions: Vec<u32> = table.per_level.iter().map(|l| l.resolution).collect();
        assert_eq!(resolutions, vec![4, 6, 10, 16, 26, 41, 67, 107]);
        let entries: u64 = 125 + 343 + 1331 + 4913 + 19683 + 3 * 65536;
        assert_eq!(entries, 223_003);
        assert_eq!(table.table_bytes, entries * 2 * 4);
        // 1 784 024 bytes: more than the assumed 1 MiB L2, within the 32 MiB L3.
        assert_eq!(table.fits_in, "L3");
        assert_eq!(table.per_level[0].fits_in, "L1");
        assert_eq!(table.per_level[7].bytes, 65536 * 8);
        assert_eq!(table.per_level[7].fits_in, "L2");
        // (70·64 + 64) + (64·64 + 64) + (64 + 1) = 8769 floats.
        assert_eq!(roofline.weight_bytes, 8769 * 4);
        assert_eq!(roofline.working_set_bytes, 8769 * 4 + entries * 8);
    }

    #[test]
    fn cache_sizes_parse_from_a_sysfs_tree() {
        let directory = tempfile::tempdir().unwrap();
        let caches = [
            ("index0", "1", "Data", "48K"),
            ("index1", "1", "Instruction", "32K"),
            ("index2", "2", "Unified", "2M"),
            ("index3", "3", "Unified", "32768K"),
        ];
        for (index, level, kind, size) in caches {
            let path = directory.path().join(index);
            std::fs::create_dir(&path).unwrap();
            std::fs::write(path.join("level"), format!("{level}\n")).unwrap();
            std::fs::write(path.join("type"), format!("{kind}\n")).unwrap();
            std::fs::write(path.join("size"), format!("{size}\n")).unwrap();
        }
        let hierarchy = CacheHierarchy::from_sysfs(directory.path()).unwrap();
        assert_eq!(hierarchy.source, "sysfs");
        let sizes: Vec<(&str, u64)> = hierarchy
            .levels
            .iter()
            .map(|l| (l.name.as_str(), l.bytes))
            .collect();
        assert_eq!(
            sizes,
            vec![("L1", 48 << 10), ("L2", 2 << 20), ("L3", 32 << 20)]
        );
        assert_eq!(hierarchy.fits_in(48 << 10), "L1");
        assert_eq!(hierarchy.fits_in((48 << 10) + 1), "L2");
        assert_eq!(hierarchy.fits_in(33 << 20), "memory");
        let empty = tempfile::tempdir().unwrap();
        assert_eq!(CacheHierarchy::from_sysfs(empty.path()), None);
        assert!(!CacheHierarchy::detect().levels.is_empty());
    }
}
