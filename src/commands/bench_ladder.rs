//! The complexity ladder of `rayvis bench`: each back end's ns per renderer
//! segment against the occluder's triangle count, over the scenes of one run,
//! and where each learned back end crosses Embree.
//!
//! Contract. [`ladder`] takes one [`LadderRung`] per scene (its triangles and
//! the segment section's median ns per segment, by back end key) and returns,
//! for every key other than the reference, its ratio to the reference at each
//! rung and its [`Crossing`]: the first rung, in order of triangles, from which
//! the key is no slower than the reference at that rung and at every larger
//! one, with the triangle count where the ratio reaches 1 interpolated
//! linearly in log triangles and log ratio between that rung and the one
//! below. A key that is no slower on every rung crosses at the smallest (no
//! interpolation); one that is slower at the largest never crosses.
//! [`ladder_chart`] draws every key as a log-log line of ns per segment
//! against triangles, the reference first.

use crate::support::chart::{draw_chart, Chart, Series, SeriesStyle};
use crate::Result;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// One rung: a scene's triangle count and its prices.
#[derive(Clone, Debug, PartialEq)]
pub struct LadderRung {
    /// The scene file.
    pub scene: String,
    /// Triangles of its occluder.
    pub triangles: u64,
    /// Median ns per segment, by back end key.
    pub ns_per_segment: BTreeMap<String, f64>,
}

/// Where a back end becomes no slower than the reference.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Crossing {
    /// The smallest rung from which it is no slower at every larger rung
    /// (`null`: slower at the largest).
    pub from_triangles: Option<u64>,
    /// The triangle count where its ratio to the reference reaches 1,
    /// interpolated between that rung and the one below (`null` when it
    /// crosses at the smallest rung or never).
    pub estimated_triangles: Option<f64>,
}

/// The `ladder` object of `rayvis bench --json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Ladder {
    /// The reference's key (`embree` or `bvh`).
    pub reference: String,
    /// Triangles of each rung, ascending.
    pub triangles: Vec<u64>,
    /// Each key's ns per segment over the reference's, at each rung (`null`
    /// where the key was not priced).
    pub ratio_to_reference: BTreeMap<String, Vec<Option<f64>>>,
    /// Each key's crossing.
    pub crossing: BTreeMap<String, Crossing>,
    /// The plot, when one was drawn.
    pub plot: Option<String>,
}

/// The ladder of `rungs` against `reference` (module docs).
pub fn ladder(rungs: &[LadderRung], reference: &str) -> Ladder {
    let mut sorted: Vec<&LadderRung> = rungs.iter().collect();
    sorted.sort_by_key(|rung| rung.triangles);
    let keys: std::collections::BTreeSet<&String> = sorted
        .iter()
        .flat_map(|rung| rung.ns_per_segment.keys())
        .filter(|key| key.as_str() != reference)
        .collect();
    let mut ratio_to_reference = BTreeMap::new();
    let mut crossing = BTreeMap::new();
    for key in keys {
        // The ratio at each rung where both were priced.
        let ratios: Vec<Option<f64>> = sorted
            .iter()
            .map(|rung| {
                let own = rung.ns_per_segment.get(key)?;
                let truth = rung.ns_per_segment.get(reference)?;
                (*truth > 0.0).then(|| own / truth)
            })
            .collect();
        crossing.insert(key.clone(), crossing_of(&sorted, &ratios));
        ratio_to_reference.insert(key.clone(), ratios);
    }
    Ladder {
        reference: reference.to_string(),
        triangles: sorted.iter().map(|rung| rung.triangles).collect(),
        ratio_to_reference,
        crossing,
        plot: None,
    }
}

/// The crossing of one key from its ratios at the sorted rungs.
fn crossing_of(rungs: &[&LadderRung], ratios: &[Option<f64>]) -> Crossing {
    let never = Crossing {
        from_triangles: None,
        estimated_triangles: None,
    };
    // Walk down from the largest rung while the key is no slower.
    let mut first = None;
    for index in (0..ratios.len()).rev() {
        match ratios[index] {
            Some(ratio) if ratio <= 1.0 => first = Some(index),
            _ => break,
        }
    }
    let Some(first) = first else {
        return never;
    };
    let estimate = match first.checked_sub(1).and_then(|below| ratios[below]) {
        // Interpolate log ratio linearly in log triangles to where it is 0.
        Some(below_ratio) => {
            let (x0, x1) = (
                (rungs[first - 1].triangles as f64).ln(),
                (rungs[first].triangles as f64).ln(),
            );
            let (y0, y1) = (below_ratio.ln(), ratios[first].unwrap_or(1.0).ln());
            let x = match y0 == y1 {
                true => x1,
                false => x0 + (x1 - x0) * y0 / (y0 - y1),
            };
            Some(x.exp())
        }
        None => None,
    };
    Crossing {
        from_triangles: Some(rungs[first].triangles),
        estimated_triangles: estimate,
    }
}

/// Draw every key's ns per segment against triangles (log-log) at `path`.
pub fn ladder_chart(rungs: &[LadderRung], reference: &str, path: &Path) -> Result<()> {
    let mut sorted: Vec<&LadderRung> = rungs.iter().collect();
    sorted.sort_by_key(|rung| rung.triangles);
    let mut keys: Vec<&String> = sorted
        .iter()
        .flat_map(|rung| rung.ns_per_segment.keys())
        .collect();
    keys.sort();
    keys.dedup();
    // The reference first, so that it takes the first colour.
    keys.sort_by_key(|key| key.as_str() != reference);
    let series = keys
        .iter()
        .enumerate()
        .map(|(index, key)| {
            let points = sorted
                .iter()
                .filter_map(|rung| {
                    let ns = rung.ns_per_segment.get(*key)?;
                    Some((rung.triangles as f64, *ns))
                })
                .collect();
            Series::new(key.as_str(), points, SeriesStyle::LineAndMarkers, index)
        })
        .collect();
    let chart = Chart {
        title: "The complexity ladder: cost per renderer shadow segment".into(),
        x_label: "occluder triangles".into(),
        y_label: "ns per segment (median round)".into(),
        log_x: true,
        log_y: true,
        series,
    };
    draw_chart(path, &chart, 900, 560)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rung(triangles: u64, prices: &[(&str, f64)]) -> LadderRung {
        LadderRung {
            scene: format!("{triangles}.toml"),
            triangles,
            ns_per_segment: prices.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
        }
    }

    #[test]
    fn a_crossing_is_interpolated_in_log_log_between_the_rungs_around_it() {
        // Embree doubles per rung of 10×; the network is flat at 100 ns. Ratios
        // 4, 2, 1/… : 100/25 = 4 at 10³, 100/50 = 2 at 10⁴, 100/200 = 0.5 at
        // 10⁵. Between 10⁴ (log ratio ln 2) and 10⁵ (ln 0.5 = −ln 2) the zero
        // is half way in log triangles: 10^4.5.
        let rungs = vec![
            rung(100_000, &[("embree", 200.0), ("neural_x", 100.0)]),
            rung(1_000, &[("embree", 25.0), ("neural_x", 100.0)]),
            rung(10_000, &[("embree", 50.0), ("neural_x", 100.0)]),
        ];
        let found = ladder(&rungs, "embree");
        assert_eq!(found.triangles, vec![1_000, 10_000, 100_000]);
        assert_eq!(
            found.ratio_to_reference["neural_x"],
            vec![Some(4.0), Some(2.0), Some(0.5)]
        );
        let crossing = &found.crossing["neural_x"];
        assert_eq!(crossing.from_triangles, Some(100_000));
        let estimate = crossing.estimated_triangles.unwrap();
        assert!(
            (estimate - 10f64.powf(4.5)).abs() < 1e-6 * estimate,
            "{estimate}"
        );
        assert!(!found.crossing.contains_key("embree"));
    }

    #[test]
    fn a_key_slower_at_the_top_never_crosses_and_one_faster_everywhere_crosses_at_the_bottom() {
        // "dip" is faster at the middle rung only: the crossing must hold from
        // its rung to the top, so it never crosses.
        let rungs = vec![
            rung(10, &[("embree", 10.0), ("dip", 20.0), ("cheap", 5.0)]),
            rung(100, &[("embree", 20.0), ("dip", 10.0), ("cheap", 5.0)]),
            rung(1000, &[("embree", 30.0), ("dip", 40.0), ("cheap", 5.0)]),
        ];
        let found = ladder(&rungs, "embree");
        assert_eq!(found.crossing["dip"].from_triangles, None);
        assert_eq!(found.crossing["dip"].estimated_triangles, None);
        assert_eq!(found.crossing["cheap"].from_triangles, Some(10));
        assert_eq!(found.crossing["cheap"].estimated_triangles, None);
    }

    #[test]
    fn a_key_missing_on_a_rung_has_no_ratio_there_and_a_gap_stops_the_crossing() {
        let rungs = vec![
            rung(10, &[("embree", 10.0), ("late", 20.0)]),
            rung(100, &[("embree", 20.0)]),
            rung(1000, &[("embree", 30.0), ("late", 10.0)]),
        ];
        let found = ladder(&rungs, "embree");
        assert_eq!(
            found.ratio_to_reference["late"],
            vec![Some(2.0), None, Some(1.0 / 3.0)]
        );
        // No price below the top rung: it crosses there, with no estimate.
        assert_eq!(found.crossing["late"].from_triangles, Some(1000));
        assert_eq!(found.crossing["late"].estimated_triangles, None);
    }

    #[test]
    fn the_chart_is_written_as_a_png() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ladder.png");
        let rungs = vec![
            rung(10, &[("embree", 10.0), ("neural_x", 20.0)]),
            rung(1000, &[("embree", 30.0), ("neural_x", 10.0)]),
        ];
        ladder_chart(&rungs, "embree", &path).unwrap();
        let image = image::open(&path).unwrap();
        assert_eq!((image.width(), image.height()), (900, 560));
    }
}
