//! Side-by-side timing on a noisy machine: every contender makes one timed pass
//! per round, in an order rotated by one place each round, so that none always
//! runs first (cold) or right after the same neighbour; the figure of each is the
//! median of its rounds, with the lowest and highest beside it.
//!
//! Contract: [`rotated_rounds`] calls each pass exactly `rounds` times (at least
//! once) and returns, per contender in the given order, the seconds each pass
//! reported, in round order.

/// Seconds of each pass per round (module docs). A pass times itself and
/// returns its seconds, so that it may leave set-up out of the figure.
pub fn rotated_rounds(passes: &mut [&mut dyn FnMut() -> f64], rounds: usize) -> Vec<Vec<f64>> {
    let count = passes.len();
    let mut seconds = vec![Vec::with_capacity(rounds.max(1)); count];
    for round in 0..rounds.max(1) {
        for step in 0..count {
            let index = (round + step) % count;
            seconds[index].push(passes[index]());
        }
    }
    seconds
}

/// Median of `values` (mean of the middle two for an even count; 0 for none).
pub fn median(values: &[f64]) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    match sorted.len() {
        0 => 0.0,
        n if n % 2 == 1 => sorted[n / 2],
        n => 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::RefCell;

    #[test]
    fn each_pass_runs_once_per_round_in_a_rotated_order() {
        let order = RefCell::new(Vec::new());
        let mut first = || {
            order.borrow_mut().push('a');
            1.0
        };
        let mut second = || {
            order.borrow_mut().push('b');
            2.0
        };
        let mut third = || {
            order.borrow_mut().push('c');
            3.0
        };
        let seconds = rotated_rounds(&mut [&mut first, &mut second, &mut third], 3);
        assert_eq!(seconds, [vec![1.0; 3], vec![2.0; 3], vec![3.0; 3]]);
        let order: String = order.into_inner().into_iter().collect();
        assert_eq!(order, "abcbcacab");
        // Zero rounds still runs every pass once.
        let mut only = || 5.0;
        assert_eq!(rotated_rounds(&mut [&mut only], 0), [vec![5.0]]);
    }

    #[test]
    fn medians_of_odd_even_and_empty_sets() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&[]), 0.0);
    }
}
