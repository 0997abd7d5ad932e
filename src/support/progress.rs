//! Progress on stderr, with one look for every long stage: a bar with a count,
//! a rate and an ETA where the amount of work is known, a spinner where it is
//! not. A hidden bar (`shown = false`) accepts the same calls and draws nothing;
//! indicatif also draws nothing when stderr is not a terminal.

use indicatif::{ProgressBar, ProgressStyle};

/// A bar over `total` units of work (`unit` names them: "rows", "tiles"),
/// labelled `label` (e.g. "sampling", "epoch 3/30").
pub fn bar(label: &str, unit: &str, total: u64, shown: bool) -> ProgressBar {
    if !shown {
        return ProgressBar::hidden();
    }
    let template = format!(
        "{{prefix}} [{{bar:40}}] {{human_pos}}/{{human_len}} {unit} ({{per_sec}}, eta {{eta}})"
    );
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template(&template)
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix(label.to_string());
    bar
}

/// A spinner for work of unknown length; callers print stages above it.
pub fn spinner() -> ProgressBar {
    let spinner = ProgressBar::new_spinner();
    spinner.enable_steady_tick(std::time::Duration::from_millis(200));
    spinner
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hidden_bar_counts_without_drawing() {
        let hidden = bar("sampling", "rows", 10, false);
        assert!(hidden.is_hidden());
        hidden.inc(4);
        assert_eq!(hidden.position(), 4);
    }

    #[test]
    fn a_shown_bar_carries_its_label_and_length() {
        let shown = bar("epoch 3/30", "rows", 1000, true);
        assert_eq!(shown.prefix(), "epoch 3/30");
        assert_eq!(shown.length(), Some(1000));
    }
}
