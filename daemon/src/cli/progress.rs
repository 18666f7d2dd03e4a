//! A terminal progress bar for the core's long stages.

use indicatif::{ProgressBar, ProgressStyle};
use lumitexel_core::reconstruct::Progress;

/// One bar, reset at every stage.
pub struct Bar(pub ProgressBar);

impl Bar {
    pub fn new() -> Self {
        let bar = ProgressBar::new(1).with_style(
            ProgressStyle::with_template("{msg:>12} {bar:30} {pos}/{len} [{elapsed}]")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Self(bar)
    }
}

impl Progress for Bar {
    fn stage(&self, name: &str, total: u64) {
        self.0.set_message(name.to_string());
        self.0.set_length(total);
        self.0.set_position(0);
    }

    fn advance(&self, steps: u64) {
        self.0.inc(steps);
    }
}
