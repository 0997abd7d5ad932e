//! Per-light ground-shadow figures: one entry per light (distance × direction of
//! the fixed grid, or one random light), summarised by its minimum and its mean.
//!
//! Contract. A [`LightEntry`] is one light's IoU, light leak (the fraction of
//! traced shadow pixels the learned mask lights), phantom rate (the fraction of
//! lit pixels it darkens) over every pixel and over the asked pixels (those whose
//! segment the learned back end hands to the network), and the clipped share of
//! its traced shadow ([`super::ground::clipping`]). A light on the bounding sphere
//! (nominal distance ≤ `r_min · (1 + 10⁻³)`, moved just outside it) is reported
//! but kept out of the minimum and the mean of a [`LightSet`]: the headline is
//! the worst light strictly outside the bounding sphere. The per-distance mean
//! over directions ([`super::ground::DistanceIou::iou`]) can hide one bad light;
//! [`LightSet::iou_min`] cannot.

use super::ground::{
    clipping, effective_distance, Clipping, DistanceIou, GroundSettings, LightResult,
};
use crate::metrics::Confusion;
use crate::visibility::Visibility;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;

/// One light's ground-shadow figures (the entries of `iou_by_light`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LightEntry {
    /// Nominal distance of the light (its centre) from the object's centre.
    pub distance: f32,
    /// Distance used (moved just outside the bounding sphere if needed).
    pub effective_distance: f32,
    /// Elevation of the light's direction above the plane, degrees.
    pub elevation: f32,
    /// Azimuth of that direction about the plane normal, degrees.
    pub azimuth: f32,
    /// Sphere-light radius (0: a point light).
    pub radius: f32,
    /// The light's position (centre).
    pub position: [f32; 3],
    /// The light was moved onto the bounding sphere (kept out of the minimum).
    pub on_bounding_sphere: bool,
    /// IoU of the learned mask against the traced one.
    pub iou: f64,
    /// Light leak: traced shadow pixels the learned mask lights.
    pub leak: f64,
    /// Phantom rate over every lit pixel.
    pub phantom: f64,
    /// Phantom rate over the lit pixels whose segment the network is asked.
    pub phantom_asked: f64,
    /// Traced shadow pixels.
    pub traced_shadow_pixels: u64,
    /// Pixels whose segment the network is asked.
    pub asked_pixels: u64,
    /// Share of the traced shadow outside the evaluated square.
    pub clipped_share: f64,
    /// The traced shadow reaches the larger square's border too.
    pub shadow_unbounded: bool,
}

impl LightEntry {
    /// The entry of `result` at nominal `distance` (used: `effective`), for a
    /// light of `radius`, with the bounding sphere `r_min` and its `clip`.
    pub fn of(
        result: &LightResult,
        (distance, effective): (f32, f32),
        radius: f32,
        r_min: f32,
        clip: Clipping,
    ) -> Self {
        let c = &result.confusion;
        LightEntry {
            distance,
            effective_distance: effective,
            elevation: result.elevation,
            azimuth: result.azimuth,
            radius,
            position: result.position,
            on_bounding_sphere: distance <= r_min * (1.0 + 1e-3),
            iou: result.iou,
            leak: c.false_negative_rate(),
            phantom: c.false_positive_rate(),
            phantom_asked: result.confusion_asked.false_positive_rate(),
            traced_shadow_pixels: c.true_positive + c.false_negative,
            asked_pixels: result.confusion_asked.total(),
            clipped_share: clip.share,
            shadow_unbounded: clip.unbounded,
        }
    }

    /// A short name of the light for the report.
    pub fn label(&self) -> String {
        let radius = if self.radius > 0.0 {
            format!(", sphere radius {:.2}", self.radius)
        } else {
            String::new()
        };
        // Two decimals at most: "1.5" for a grid distance, "2.76" for a random one.
        let distance = (self.distance * 100.0).round() / 100.0;
        format!(
            "d = {distance}, elevation {:.0}°, azimuth {:.0}°{radius}",
            self.elevation, self.azimuth
        )
    }
}

/// Leak and phantom of a set of masks, the phantom also over the asked pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct MaskRates {
    /// Traced shadow pixels the learned masks light.
    pub leak: f64,
    /// Lit pixels the learned masks darken.
    pub phantom: f64,
    /// The same over the lit pixels whose segment the network is asked.
    pub phantom_asked: f64,
}

impl MaskRates {
    /// The rates of `all` pixels and of the `asked` ones.
    pub fn of(all: &Confusion, asked: &Confusion) -> Self {
        MaskRates {
            leak: all.false_negative_rate(),
            phantom: all.false_positive_rate(),
            phantom_asked: asked.false_positive_rate(),
        }
    }
}

/// A set of lights with their minimum and mean (module docs).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct LightSet {
    /// Every light.
    pub lights: Vec<LightEntry>,
    /// Lowest IoU over the lights outside the bounding sphere.
    pub iou_min: f64,
    /// Mean IoU over those lights.
    pub iou_mean: f64,
    /// Index in `lights` of the light of lowest IoU (`None` for no light).
    pub worst: Option<usize>,
}

impl LightSet {
    /// The set of `lights`, summarised over those outside the bounding sphere
    /// (over all of them when every light is on it; 0 for no light).
    pub fn of(lights: Vec<LightEntry>) -> Self {
        let outside: Vec<usize> = (0..lights.len())
            .filter(|&i| !lights[i].on_bounding_sphere)
            .collect();
        let counted = if outside.is_empty() {
            (0..lights.len()).collect()
        } else {
            outside
        };
        let worst = counted
            .iter()
            .copied()
            .min_by(|&a, &b| lights[a].iou.total_cmp(&lights[b].iou));
        let values: Vec<f64> = counted.iter().map(|&i| lights[i].iou).collect();
        LightSet {
            iou_min: worst.map_or(0.0, |i| lights[i].iou),
            // Mean of the counted lights (0 for none).
            iou_mean: values.iter().sum::<f64>() / values.len().max(1) as f64,
            worst,
            lights,
        }
    }

    /// The light of lowest IoU.
    pub fn worst_light(&self) -> Option<&LightEntry> {
        self.worst.map(|i| &self.lights[i])
    }
}

/// The clipping of every fixed light of `ground` (distance-major, in the order
/// of [`super::ground::iou_by_distance`]'s lights).
pub fn fixed_clippings(
    ground: &GroundSettings,
    r_min: f32,
    truth: &dyn Visibility,
) -> Vec<Clipping> {
    let lights: Vec<glam::Vec3> = ground
        .distances
        .iter()
        .flat_map(|&distance| {
            let effective = effective_distance(distance, r_min);
            ground
                .directions
                .iter()
                .map(move |&(elevation, azimuth)| effective * ground.direction(elevation, azimuth))
        })
        .collect();
    lights
        .par_iter()
        .map(|&light| clipping(ground, &[light], truth))
        .collect()
}

/// The fixed lights' entries from the rows by distance and their clippings (one
/// per light, as [`fixed_clippings`] orders them; missing ones count as unclipped).
pub fn fixed_light_set(rows: &[DistanceIou], clippings: &[Clipping], r_min: f32) -> LightSet {
    let mut clip = clippings.iter().copied();
    let lights = rows
        .iter()
        .flat_map(|row| {
            row.lights
                .iter()
                .map(|light| (row.distance, row.effective_distance, light))
                .collect::<Vec<_>>()
        })
        .map(|(distance, effective, light)| {
            let clipped = clip.next().unwrap_or_default();
            LightEntry::of(light, (distance, effective), 0.0, r_min, clipped)
        })
        .collect();
    LightSet::of(lights)
}

/// Leak and phantom per nominal distance (key: the distance as text).
pub fn mask_by_distance(rows: &[DistanceIou]) -> BTreeMap<String, MaskRates> {
    rows.iter()
        .map(|row| {
            let rates = MaskRates::of(&row.confusion, &row.confusion_asked);
            (format!("{}", row.distance), rates)
        })
        .collect()
}

/// The phantom rate over the asked pixels of every distance's masks.
pub fn asked_phantom(rows: &[DistanceIou]) -> f64 {
    rows.iter()
        .fold(Confusion::default(), |sum, row| {
            sum.merged(row.confusion_asked)
        })
        .false_positive_rate()
}

/// Leak and phantom pooled over the distances outside the bounding sphere `r_min`.
pub fn mask_outside_sphere(rows: &[DistanceIou], r_min: f32) -> MaskRates {
    let outside = rows
        .iter()
        .filter(|row| row.distance > r_min * (1.0 + 1e-3));
    let (all, asked) = outside.fold(
        (Confusion::default(), Confusion::default()),
        |(all, asked), row| (all.merged(row.confusion), asked.merged(row.confusion_asked)),
    );
    MaskRates::of(&all, &asked)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::ground::{confusion_iou, distance_row, mask_comparison};
    use crate::metrics::mask_from_text as mask;
    use crate::visibility::neural::QueryCounts;

    /// One light's result from hand-made masks (every pixel asked).
    fn light(traced: &str, learned: &str, azimuth: f32) -> LightResult {
        let (traced, learned) = (mask(traced), mask(learned));
        let asked = vec![true; traced.len()];
        let (confusion, confusion_asked) = mask_comparison(&traced, &learned, &asked);
        LightResult {
            position: [0.0; 3],
            elevation: 15.0,
            azimuth,
            iou: confusion_iou(&confusion),
            confusion,
            confusion_asked,
            routing: QueryCounts::default(),
        }
    }

    #[test]
    fn the_mean_over_directions_hides_a_bad_light_that_the_minimum_shows() {
        // Six directions at d = 2: five learned masks equal to the traced one
        // (IoU 1), one that loses 3 of the 10 shadow pixels (IoU 7/10). The
        // per-direction mean is (5 + 0.7)/6 = 0.95, which passes a 0.95 target;
        // the worst light is at 0.7. At d = 1 (the bounding sphere) a light of
        // IoU 0 is reported but does not count.
        let traced = "#####..... #####.....";
        let bad = "####...... ###.......";
        let mut lights: Vec<LightResult> = (0..5)
            .map(|k| light(traced, traced, 60.0 * k as f32))
            .collect();
        lights.push(light(traced, bad, 300.0));
        let row = distance_row(2.0, 2.0, lights);
        assert!((row.iou - 0.95).abs() < 1e-12, "{}", row.iou);
        let sphere = distance_row(
            1.0,
            1.001,
            vec![light(traced, ".......... ..........", 0.0)],
        );
        let rows = [sphere, row];
        let set = fixed_light_set(&rows, &[], 1.0);
        assert_eq!(set.lights.len(), 7);
        assert!(set.lights[0].on_bounding_sphere && !set.lights[1].on_bounding_sphere);
        assert!((set.iou_min - 0.7).abs() < 1e-12, "{}", set.iou_min);
        let worst = set.worst_light().unwrap();
        assert_eq!((worst.distance, worst.azimuth), (2.0, 300.0));
        assert!((worst.leak - 0.3).abs() < 1e-12);
        // Mean over the six lights outside the sphere.
        assert!((set.iou_mean - 5.7 / 6.0).abs() < 1e-12);
        // The old figure, the lowest per-distance mean off the sphere, is 0.95.
        assert!(rows[1].iou > set.iou_min + 0.2);
        // Leak per distance: 3 of 60 shadow pixels at d = 2, all 10 at d = 1;
        // outside the sphere only d = 2 counts.
        let by_distance = mask_by_distance(&rows);
        assert!((by_distance["2"].leak - 3.0 / 60.0).abs() < 1e-12);
        assert_eq!(by_distance["1"].leak, 1.0);
        assert!((mask_outside_sphere(&rows, 1.0).leak - 3.0 / 60.0).abs() < 1e-12);
    }

    #[test]
    fn a_set_with_every_light_on_the_sphere_falls_back_to_all_and_none_is_zero() {
        let rows = [distance_row(
            1.0,
            1.001,
            vec![light("##..", "#...", 0.0), light("##..", "##..", 90.0)],
        )];
        let set = fixed_light_set(&rows, &[], 1.0);
        assert_eq!((set.iou_min, set.iou_mean), (0.5, 0.75));
        let empty = LightSet::of(Vec::new());
        assert_eq!((empty.iou_min, empty.worst), (0.0, None));
    }
}
