//! The training progress bar: epoch, MSE and mu; silent when stderr is not a terminal.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use sysid_core::optim::{Control, Progress};

pub struct TrainBar {
    bar: ProgressBar,
    trial: Option<usize>,
}

/// A progress bar drawn with `template` on stderr, hidden when quiet or when stderr is not
/// a terminal.
pub fn bar(quiet: bool, template: &str) -> ProgressBar {
    let target = if quiet || !std::io::stderr().is_terminal() {
        ProgressDrawTarget::hidden()
    } else {
        ProgressDrawTarget::stderr()
    };
    let bar = ProgressBar::with_draw_target(Some(0), target);
    bar.set_style(
        ProgressStyle::with_template(template)
            .expect("the template is valid")
            .progress_chars("=> "),
    );
    bar
}

impl TrainBar {
    pub fn new(quiet: bool) -> Self {
        TrainBar {
            bar: bar(
                quiet,
                "{prefix} [{bar:30}] epoch {pos}/{len} {msg} ({elapsed})",
            ),
            trial: None,
        }
    }

    /// Observer for the trainer: updates the bar, never cancels.
    pub fn observe(&mut self, p: &Progress) -> Control {
        if self.trial != Some(p.trial) {
            self.trial = Some(p.trial);
            self.bar.set_length(p.epochs as u64);
            self.bar
                .set_prefix(format!("trial {}/{}", p.trial + 1, p.trials));
        }
        self.bar.set_position(p.epoch.epoch as u64);
        let mu = p
            .epoch
            .mu
            .map(|m| format!(" mu {m:.0e}"))
            .unwrap_or_default();
        self.bar.set_message(format!("mse {:.4e}{mu}", p.epoch.mse));
        Control::Continue
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
