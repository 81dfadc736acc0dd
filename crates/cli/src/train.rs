//! `gimbal-sysid train`: one flow for every structure, through the core's one door
//! ([`sysid_core::train::fit`]).

use crate::data_args::{check_output_path, Record, StartArgs};
use crate::eval::print_metrics;
use crate::progress::TrainBar;
use crate::train_args::{Structure, TrainArgs};
use crate::validate::print_stability;
use anyhow::Result;
use std::borrow::Cow;
use std::path::{Path, PathBuf};
use sysid_core::narx::TrainMode;
use sysid_core::optim::{Control, Phase, Progress, StopReason, TrialReport};
use sysid_core::stability;
use sysid_core::train::{self, Checked, Outcome, Settings};
use sysid_core::{Dataset, Model};
use sysid_io::ModelFile;

/// What watches a training run: every epoch (and may cancel), then the end of the fit,
/// before the report is written.
pub trait Watch: Send {
    fn observe(&mut self, progress: &Progress) -> Control;
    fn finish(&mut self);
}

impl Watch for TrainBar {
    fn observe(&mut self, progress: &Progress) -> Control {
        TrainBar::observe(self, progress)
    }
    fn finish(&mut self) {
        TrainBar::finish(self)
    }
}

pub fn run(args: &TrainArgs) -> Result<()> {
    run_watched(args, &mut TrainBar::new(args.quiet))
}

/// `train` with `watch` seeing the run: the progress bar, or a workbench job.
pub fn run_watched(args: &TrainArgs, watch: &mut dyn Watch) -> Result<()> {
    let mut inputs: Vec<&Path> = args.data.data.iter().map(PathBuf::as_path).collect();
    inputs.extend(args.validation.as_deref().map(Path::new));
    inputs.extend(args.state.from.as_deref());
    check_output_path(&args.output, &inputs)?;
    let records = args.data.load()?;
    let validation = args.load_validation()?;
    let fitted = fit(args, &records, validation.as_ref(), watch)?;
    report(args, &records, fitted)
}

/// A training as `train` runs it: its checked settings and the outcome.
pub struct Fitted {
    pub checked: Checked,
    pub outcome: Outcome,
}

/// Trains on `records` (loaded from `args.data`) as `train` does, with early stopping on
/// `validation`; nothing printed or written.
pub fn fit(
    args: &TrainArgs,
    records: &[Record],
    validation: Option<&Record>,
    watch: &mut dyn Watch,
) -> Result<Fitted> {
    let settings = args.settings()?;
    let first = &records[0].dataset;
    let checked = settings.check(first.n_inputs(), first.n_outputs())?;
    // State models see their records as eval will: at rest over the initialisation window
    // when asked (the networks' trainer applies --rest-start itself, to its simulations).
    let state_model = !matches!(args.structure, Structure::Network(_));
    let init = args.init;
    let at_rest = args.rest_start && state_model;
    fn prepare(r: &Record, at_rest: bool, init: usize) -> Cow<'_, Dataset> {
        if at_rest {
            Cow::Owned(r.dataset.rest_start(init.max(1)))
        } else {
            Cow::Borrowed(&r.dataset)
        }
    }
    let data: Vec<Cow<Dataset>> = records.iter().map(|r| prepare(r, at_rest, init)).collect();
    let val: Vec<Cow<Dataset>> = validation
        .iter()
        .map(|r| prepare(r, at_rest, init))
        .collect();
    let (data_refs, val_refs): (Vec<&Dataset>, Vec<&Dataset>) = (
        data.iter().map(|d| d.as_ref()).collect(),
        val.iter().map(|d| d.as_ref()).collect(),
    );
    let outcome = train::fit(&checked, &data_refs, &val_refs, &mut |p| watch.observe(p));
    watch.finish();
    Ok(Fitted {
        checked,
        outcome: outcome?,
    })
}

/// What `train` prints after the fit on `records`, and the model file it writes.
fn report(args: &TrainArgs, records: &[Record], fitted: Fitted) -> Result<()> {
    let Fitted { checked, outcome } = fitted;
    let init = args.init;
    let n_params = n_params(&outcome.model);
    let samples = records.iter().map(|r| r.dataset.len()).sum::<usize>();
    if samples < 10 * n_params {
        eprintln!(
            "note: {samples} samples for {n_params} parameters, fewer than 10 a parameter: the model may fit the noise; check it on other data"
        );
    }
    match checked.narx() {
        Some(c) => {
            let s = c.structure();
            outln!(
                "{} {}, input lags {:?}, output lags {:?}, {n_params} parameters; {} on {} record(s), {samples} samples",
                s.kind(),
                c.topology()
                    .sizes()
                    .iter()
                    .map(|n| n.to_string())
                    .collect::<Vec<_>>()
                    .join("-"),
                s.input_lags(),
                s.output_lags(),
                args.algorithm,
                records.len(),
            );
        }
        None => outln!(
            "{}, {n_params} parameters, trained on the free-run error of {} record(s), {samples} samples",
            args.structure,
            records.len(),
        ),
    }
    let p = &outcome.provenance;
    let error: &str = match &p.settings {
        Settings::Narx(s) if s.mode == TrainMode::FreeRun => "free-run",
        Settings::Narx(_) => "one-step",
        _ => "free run",
    };
    print_trials(
        &format!("{}, {error}", p.settings.mse_unit()),
        &p.trials,
        p.best,
        n_params,
    );
    let model = &outcome.model;
    let mode = model.default_mode();
    // Scored as eval scores it, with the same initial window and rest rule.
    let start = StartArgs {
        init,
        rest_start: args.rest_start,
    };
    for r in records {
        let ds = start.prepare(model, &r.dataset);
        let what = format!("training data {}", r.path.display());
        match model.evaluate(&ds, mode, init) {
            Ok(m) => print_metrics(&what, mode, &ds, &m),
            Err(e) => outln!("{mode} on {what}: {e}"),
        }
        let stability = stability::assess(model, &r.dataset, init, args.rest_start)?;
        print_stability(&what, &stability, false);
    }
    if let Model::Hybrid(h) = model {
        let p = h.physics();
        outln!(
            "physical parameters: J {:.6e} kg m^2, c {:.6e} N m s/rad, K {:.6e} N m/A",
            p.inertia,
            p.damping,
            p.torque_constant
        );
    }
    if let Model::Equations(m) = model {
        let eq = m.equations();
        let free: Vec<String> = eq
            .parameters
            .iter()
            .filter(|p| p.free)
            .map(|p| format!("{} {:.6e} {}", p.name, p.value, p.unit))
            .collect();
        outln!("fitted parameters of `{}`: {}", eq.name, free.join(", "));
    }
    ModelFile::new(outcome.model, Some(outcome.provenance)).save(&args.output)?;
    outln!("model written to {}", args.output.display());
    Ok(())
}

/// Trained parameters of a model.
fn n_params(model: &Model) -> usize {
    match model {
        Model::Neural(m) => m.params().len(),
        Model::Hybrid(m) => m.params().len(),
        Model::NeuralSs(m) => m.params().len(),
        Model::Equations(m) => m.params().len(),
        Model::Physics(_) => 0,
    }
}

/// One line per trial: seed, epochs, stop reason, training MSE (in `mse_unit`), time, and
/// the validation MSE and effective parameters where there are any.
pub(crate) fn print_trials(mse_unit: &str, trials: &[TrialReport], best: usize, n_params: usize) {
    outln!(
        "trial  seed  epochs  stop                       training MSE ({mse_unit:<18})  time (s)"
    );
    for (i, t) in trials.iter().enumerate() {
        outln!(
            "{:>5} {:>5} {:>7}  {:<26} {:>31.6e} {:>9.3}{}",
            i + 1,
            t.seed,
            t.epochs(),
            t.stop().describe(),
            t.mse,
            t.wall_time_s,
            [
                t.val_mse.map(|v| format!("  validation MSE {v:.6e}")),
                t.effective_params
                    .map(|g| format!("  effective parameters {g:.1} of {n_params}")),
                (i == best).then(|| "  <- kept".to_string()),
            ]
            .into_iter()
            .flatten()
            .collect::<String>()
        );
        if t.phases.len() > 1 {
            for phase in &t.phases {
                print_phase(phase);
            }
        }
    }
}

/// One phase under its trial: epochs, stop, the MSE from its start to its end, and in words
/// what a reader should not miss: a phase cut off while still improving, or one that barely
/// moved.
fn print_phase(phase: &Phase) {
    let (Some(first), Some(last)) = (phase.record.first(), phase.record.last()) else {
        return;
    };
    let improving = phase.stop == StopReason::Epochs
        && phase.record.len() > 1
        && last.mse < phase.record[phase.record.len() - 2].mse * (1.0 - 1e-3);
    let moved = (first.mse - last.mse).abs() / first.mse.abs().max(f64::MIN_POSITIVE);
    let notes = [
        improving.then_some("still improving at its epoch limit"),
        (moved < 0.01).then_some("its MSE moved less than 1 %"),
    ]
    .into_iter()
    .flatten()
    .collect::<Vec<_>>()
    .join("; ");
    outln!(
        "      phase {:<22} {:>6} epochs  {:<26} MSE {:.4e} -> {:.4e}{}",
        phase.label,
        last.epoch,
        phase.stop.describe(),
        first.mse,
        last.mse,
        if notes.is_empty() {
            String::new()
        } else {
            format!("  ({notes})")
        }
    );
}
