//! Image and classification metrics: MSE, IoU of shadow masks, the confusion matrix.
//!
//! Conventions: images are flat `f32` slices of equal length (any channel count;
//! the MSE averages over every value); masks are `bool` slices with `true` =
//! in shadow / occluded (the crate's label `y = 1`). The confusion matrix is laid
//! out as rows = true class, columns = predicted class, class 0 = visible, class 1
//! = occluded; "normalised" divides each row by its true-class count (thesis
//! Fig. 6.1). A false negative is light leaking through the object (truth occluded,
//! predicted visible); a false positive is a phantom shadow.

use serde::Serialize;

/// Mean squared error between two images of equal length (0 for empty images).
pub fn mse(reference: &[f32], test: &[f32]) -> f64 {
    assert_eq!(reference.len(), test.len(), "images of equal size");
    if reference.is_empty() {
        return 0.0;
    }
    // Sum in f64: a frame has millions of values and f32 sums would drift.
    let sum: f64 = reference
        .iter()
        .zip(test)
        .map(|(&a, &b)| {
            let d = a as f64 - b as f64;
            d * d
        })
        .sum();
    sum / reference.len() as f64
}

/// Per-pixel squared error averaged over `channels` values per pixel (an MSE heat map).
pub fn squared_error_map(reference: &[f32], test: &[f32], channels: usize) -> Vec<f32> {
    assert_eq!(reference.len(), test.len(), "images of equal size");
    assert!(channels > 0 && reference.len().is_multiple_of(channels));
    reference
        .chunks_exact(channels)
        .zip(test.chunks_exact(channels))
        .map(|(a, b)| {
            let sum: f32 = a.iter().zip(b).map(|(&x, &y)| (x - y) * (x - y)).sum();
            sum / channels as f32
        })
        .collect()
}

/// Intersection over union of two masks; 1 when both are empty (they agree).
pub fn iou(reference: &[bool], test: &[bool]) -> f64 {
    assert_eq!(reference.len(), test.len(), "masks of equal size");
    // |A ∩ B| and |A ∪ B| in one pass.
    let mut intersection = 0u64;
    let mut union = 0u64;
    for (&a, &b) in reference.iter().zip(test) {
        intersection += (a && b) as u64;
        union += (a || b) as u64;
    }
    if union == 0 {
        1.0
    } else {
        intersection as f64 / union as f64
    }
}

/// Counts of a binary classification (class 1 = occluded).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct Confusion {
    /// Truth visible, predicted visible.
    pub true_negative: u64,
    /// Truth visible, predicted occluded (phantom shadow).
    pub false_positive: u64,
    /// Truth occluded, predicted visible (light leaking through).
    pub false_negative: u64,
    /// Truth occluded, predicted occluded.
    pub true_positive: u64,
}

impl Confusion {
    /// Count `truth` against `predicted`.
    pub fn from_labels(truth: &[bool], predicted: &[bool]) -> Confusion {
        assert_eq!(truth.len(), predicted.len(), "one prediction per label");
        let mut confusion = Confusion::default();
        for (&t, &p) in truth.iter().zip(predicted) {
            confusion.add(t, p);
        }
        confusion
    }

    /// Add one (truth, prediction) pair.
    pub fn add(&mut self, truth: bool, predicted: bool) {
        match (truth, predicted) {
            (false, false) => self.true_negative += 1,
            (false, true) => self.false_positive += 1,
            (true, false) => self.false_negative += 1,
            (true, true) => self.true_positive += 1,
        }
    }

    /// Sum of two confusion matrices.
    pub fn merged(self, other: Confusion) -> Confusion {
        Confusion {
            true_negative: self.true_negative + other.true_negative,
            false_positive: self.false_positive + other.false_positive,
            false_negative: self.false_negative + other.false_negative,
            true_positive: self.true_positive + other.true_positive,
        }
    }

    /// Number of pairs counted.
    pub fn total(&self) -> u64 {
        self.true_negative + self.false_positive + self.false_negative + self.true_positive
    }

    /// Fraction predicted correctly (0 for no pairs).
    pub fn accuracy(&self) -> f64 {
        ratio(self.true_negative + self.true_positive, self.total())
    }

    /// FN / (FN + TP): the fraction of occluded rays answered visible.
    pub fn false_negative_rate(&self) -> f64 {
        ratio(
            self.false_negative,
            self.false_negative + self.true_positive,
        )
    }

    /// FP / (FP + TN): the fraction of visible rays answered occluded.
    pub fn false_positive_rate(&self) -> f64 {
        ratio(
            self.false_positive,
            self.false_positive + self.true_negative,
        )
    }

    /// Row-normalised matrix `[[TN, FP], [FN, TP]] / row sums` (rows = truth).
    pub fn normalised(&self) -> [[f64; 2]; 2] {
        let visible = self.true_negative + self.false_positive;
        let occluded = self.false_negative + self.true_positive;
        [
            [
                ratio(self.true_negative, visible),
                ratio(self.false_positive, visible),
            ],
            [
                ratio(self.false_negative, occluded),
                ratio(self.true_positive, occluded),
            ],
        ]
    }

    /// Class distribution of the truth: `[fraction visible, fraction occluded]`.
    pub fn class_distribution(&self) -> [f64; 2] {
        let total = self.total();
        [
            ratio(self.true_negative + self.false_positive, total),
            ratio(self.false_negative + self.true_positive, total),
        ]
    }
}

fn ratio(numerator: u64, denominator: u64) -> f64 {
    if denominator == 0 {
        0.0
    } else {
        numerator as f64 / denominator as f64
    }
}

/// A mask drawn as text for tests: `#` in shadow, `.` lit, whitespace ignored
/// (rows are laid out by the caller's width).
#[cfg(test)]
pub(crate) fn mask_from_text(text: &str) -> Vec<bool> {
    text.chars()
        .filter(|c| !c.is_whitespace())
        .map(|c| c == '#')
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_of_hand_made_masks() {
        // Two 4×4 squares of 2×2 overlapping in one pixel: |A∩B| = 1, |A∪B| = 7.
        let a = mask_from_text("##.. ##.. .... ....");
        let b = mask_from_text(".... .##. .##. ....");
        assert!((iou(&a, &b) - 1.0 / 7.0).abs() < 1e-12);
        assert_eq!(iou(&a, &a), 1.0);
        assert_eq!(iou(&mask_from_text("...."), &mask_from_text("....")), 1.0);
        assert_eq!(iou(&mask_from_text("##.."), &mask_from_text("..##")), 0.0);
    }

    #[test]
    fn mse_of_known_images() {
        assert_eq!(mse(&[0.0, 1.0, 2.0, 3.0], &[0.0, 1.0, 2.0, 3.0]), 0.0);
        // Errors 1, −2 (squares 1, 4) over four values: 5/4.
        assert!((mse(&[0.0, 1.0, 2.0, 3.0], &[1.0, 1.0, 0.0, 3.0]) - 1.25).abs() < 1e-12);
        let map = squared_error_map(&[0.0, 0.0, 0.0, 1.0, 1.0, 1.0], &[1.0; 6], 3);
        assert_eq!(map, vec![1.0, 0.0]);
    }

    #[test]
    fn confusion_of_hand_made_labels() {
        let truth = mask_from_text("##.. ##.. .... ....");
        let predicted = mask_from_text("#... ###. .... ...#");
        let c = Confusion::from_labels(&truth, &predicted);
        assert_eq!(
            c,
            Confusion {
                true_negative: 10,
                false_positive: 2,
                false_negative: 1,
                true_positive: 3
            }
        );
        assert!((c.accuracy() - 13.0 / 16.0).abs() < 1e-12);
        assert!((c.false_negative_rate() - 0.25).abs() < 1e-12);
        assert!((c.false_positive_rate() - 2.0 / 12.0).abs() < 1e-12);
        let n = c.normalised();
        assert!((n[0][0] - 10.0 / 12.0).abs() < 1e-12 && (n[0][1] - 2.0 / 12.0).abs() < 1e-12);
        assert!((n[1][0] - 0.25).abs() < 1e-12 && (n[1][1] - 0.75).abs() < 1e-12);
        assert_eq!(c.class_distribution(), [0.75, 0.25]);
        assert_eq!(Confusion::default().normalised(), [[0.0; 2]; 2]);
    }
}
