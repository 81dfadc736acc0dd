//! `gimbal-sysid study`: the thesis's four studies in one command, on the digital twin or on
//! a folder of the seven data sets, with one-step and free-run figures side by side, the
//! thesis's numbers beside ours, figures, and a report (Markdown, HTML, results.json).

mod plan;
mod plots;
mod report;
mod stages;
mod tables;

use crate::data_args::StartArgs;
use crate::plant::PlantSel;
use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;
use sysid_core::gimbal::datasets::{thesis_sets, FS, NAMES};
use sysid_core::optim::{Control, TrialReport};
use sysid_core::train::{self, Settings};
use sysid_core::{CoreError, Dataset, Metrics, Mode, Model};
use sysid_io::{read_dataset, ReadOptions};

use plan::Spec;

#[derive(Args, Debug)]
pub struct StudyArgs {
    /// Folder holding the seven data sets as sine5.csv, sine35.csv, multifreq.csv,
    /// sines_multi.csv, chirp.csv, random.csv and step.csv (columns u and y, or input then
    /// output; the layout `datasets` writes). Default: measure them on the digital twin.
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    #[command(flatten)]
    pub plant: PlantSel,
    /// Trials per network, each from fresh Nguyen-Widrow weights (the thesis ran 3).
    #[arg(long, default_value_t = 3)]
    pub trials: usize,
    /// Seed of the twin's data sets and of the initial weights (trial i uses seed + i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Epochs per training (per phase in free-run training); the thesis ran 200.
    #[arg(long, default_value_t = 200)]
    pub epochs: usize,
    /// A reduced study for a quick look and the tests: 1 trial, 10 epochs.
    #[arg(long)]
    pub quick: bool,
    /// With --data: the records start at rest, so free runs start from the mean of the
    /// first samples rather than from each noisy one (always on for the twin's sets).
    #[arg(long)]
    pub rest_start: bool,
    /// Folder (created if missing) for report.md, report.html, results.json, figures/ and
    /// models/.
    #[arg(long, default_value = "report", value_name = "DIR")]
    pub out: PathBuf,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// The settings a study ran with, as results.json records them.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Config {
    pub data: String,
    pub seed: u64,
    pub trials: usize,
    pub epochs: usize,
    pub quick: bool,
    pub rest_start: bool,
    pub threads: usize,
}

pub fn run(args: &StudyArgs) -> Result<()> {
    let started = Instant::now();
    anyhow::ensure!(
        (1..=100).contains(&args.trials),
        "--trials must be between 1 and 100, got {}",
        args.trials
    );
    anyhow::ensure!(args.epochs >= 1, "--epochs must be at least 1");
    let (trials, epochs) = if args.quick {
        (1, 10)
    } else {
        (args.trials, args.epochs)
    };
    std::fs::create_dir_all(args.out.join("figures"))
        .and_then(|()| std::fs::create_dir_all(args.out.join("models")))
        .with_context(|| format!("--out {}: cannot create the folder", args.out.display()))?;
    let (sets, source) = match &args.data {
        Some(dir) => (
            read_sets(dir)?,
            format!("the data sets in {}", dir.display()),
        ),
        None => {
            let params = args.plant.params()?;
            let sets = thesis_sets(&params, args.seed)?
                .into_iter()
                .map(|s| Dataset::siso(s.name, FS, s.u, s.run.y))
                .collect::<sysid_core::Result<Vec<_>>>()?;
            let plant = match args.plant.plant.as_str() {
                "twin" => "the digital twin (docs/plant.toml)".to_string(),
                other => format!("the plant `{other}`"),
            };
            (sets, format!("{plant}, data seed {}", args.seed))
        }
    };
    let config = Config {
        data: source,
        seed: args.seed,
        trials,
        epochs,
        quick: args.quick,
        rest_start: args.data.is_none() || args.rest_start,
        threads: rayon::current_num_threads(),
    };
    eprintln!(
        "study on {}: {} trials, {} epochs, report in {}",
        config.data,
        trials,
        epochs,
        args.out.display()
    );
    let mut lab = Lab::new(&sets, &config, args.quiet);
    let results = stages::run_all(&mut lab)?;
    lab.bar.finish_and_clear();
    report::write(&args.out, &lab, &results, started)?;
    Ok(())
}

/// The seven sets from `dir`, in the thesis's order; every missing file is named.
fn read_sets(dir: &std::path::Path) -> Result<Vec<Dataset>> {
    let paths: Vec<PathBuf> = NAMES.iter().map(|n| dir.join(format!("{n}.csv"))).collect();
    let missing: Vec<String> = paths
        .iter()
        .filter(|p| !p.is_file())
        .map(|p| p.display().to_string())
        .collect();
    anyhow::ensure!(
        missing.is_empty(),
        "--data {}: the study needs the seven thesis sets; missing: {}",
        dir.display(),
        missing.join(", ")
    );
    paths
        .iter()
        .zip(NAMES)
        .map(|(p, name)| {
            let loaded = read_dataset(p, &ReadOptions::default())?;
            anyhow::ensure!(
                loaded.dataset.n_inputs() == 1 && loaded.dataset.n_outputs() == 1,
                "{}: the study takes one input and one output, found {} and {}",
                p.display(),
                loaded.dataset.n_inputs(),
                loaded.dataset.n_outputs()
            );
            let ds = loaded.dataset;
            Ok(Dataset::siso(
                name,
                ds.fs(),
                ds.inputs()[0].data.clone(),
                ds.outputs()[0].data.clone(),
            )?)
        })
        .collect()
}

/// Index of set `name` in [`NAMES`].
pub fn set_index(name: &str) -> usize {
    NAMES.iter().position(|n| *n == name).unwrap_or(0)
}

/// One trained trial.
pub struct Trained {
    pub model: Model,
    pub report: TrialReport,
}

/// Which network, on which set, which trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct JobKey {
    pub spec: &'static str,
    pub set: usize,
    pub trial: usize,
}

/// The study's workshop: the data, every trained trial, the progress bar.
pub struct Lab<'a> {
    pub sets: &'a [Dataset],
    pub config: &'a Config,
    pub trained: BTreeMap<JobKey, Trained>,
    pub bar: ProgressBar,
    terminal: bool,
}

impl<'a> Lab<'a> {
    fn new(sets: &'a [Dataset], config: &'a Config, quiet: bool) -> Self {
        let terminal = !quiet && std::io::stderr().is_terminal();
        let target = if terminal {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        };
        let bar = ProgressBar::with_draw_target(Some(0), target);
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix} [{bar:20}] {pos}/{len} trainings ({elapsed}) {wide_msg}",
            )
            .expect("the template is valid")
            .progress_chars("=> "),
        );
        Lab {
            sets,
            config,
            trained: BTreeMap::new(),
            bar,
            terminal,
        }
    }

    /// Announces a stage: on the bar in a terminal, else as a line on stderr.
    fn stage(&self, number: usize, name: &str, jobs: usize) {
        let prefix = format!("stage {number}/4 {name}");
        if !self.terminal {
            eprintln!("{prefix}: {jobs} trainings");
        }
        self.bar.set_prefix(prefix);
        self.bar
            .set_length(self.bar.length().unwrap_or(0) + jobs as u64);
    }

    /// Trains every trial of every (spec, set) pair not trained yet, in parallel. Each trial
    /// has its own seed, so the results do not depend on the order or the thread count.
    fn train(&mut self, number: usize, name: &str, jobs: &[(&Spec, usize)]) -> Result<()> {
        let todo: Vec<(&Spec, JobKey)> = jobs
            .iter()
            .flat_map(|&(spec, set)| {
                (0..self.config.trials).map(move |trial| {
                    (
                        spec,
                        JobKey {
                            spec: spec.id,
                            set,
                            trial,
                        },
                    )
                })
            })
            .filter(|(_, key)| !self.trained.contains_key(key))
            .collect();
        self.stage(number, name, todo.len());
        let done: Vec<(JobKey, Result<Trained>)> = todo
            .par_iter()
            .map(|&(spec, key)| {
                let trained = self.train_one(spec, key);
                self.bar.inc(1);
                (key, trained)
            })
            .collect();
        for (key, trained) in done {
            let trained = trained.with_context(|| {
                format!(
                    "training {} on {} (trial {})",
                    key.spec,
                    self.sets[key.set].name(),
                    key.trial + 1
                )
            })?;
            self.trained.insert(key, trained);
        }
        Ok(())
    }

    fn train_one(&self, spec: &Spec, key: JobKey) -> Result<Trained> {
        let c = self.config;
        let settings = spec.settings(c.epochs, c.seed, key.trial, c.rest_start);
        let checked = Settings::Narx(settings).check(1, 1)?;
        let ds = &self.sets[key.set];
        let what = format!(
            "{} on {}, trial {}/{}",
            spec.label,
            ds.name(),
            key.trial + 1,
            c.trials
        );
        let mut outcome = train::fit(&checked, &[ds], &[], &mut |p| {
            self.bar
                .set_message(format!("{what}, epoch {}", p.epoch.epoch));
            Control::Continue
        })?;
        Ok(Trained {
            model: outcome.model,
            report: outcome.provenance.trials.swap_remove(0),
        })
    }

    /// Every trial of `spec` on `set`, in trial order.
    pub fn trials(&self, spec: &Spec, set: usize) -> Vec<&Trained> {
        (0..self.config.trials)
            .filter_map(|trial| {
                self.trained.get(&JobKey {
                    spec: spec.id,
                    set,
                    trial,
                })
            })
            .collect()
    }

    /// The trial with the lowest training MSE, as `train --trials` keeps.
    pub fn kept(&self, spec: &Spec, set: usize) -> &Trained {
        self.trials(spec, set)
            .into_iter()
            .min_by(|a, b| a.report.mse.total_cmp(&b.report.mse))
            .expect("every spec in a table was trained")
    }

    /// The record as `model` starts on it in `mode`: free runs of rest-start records begin
    /// from the mean of the first samples, as `eval --rest-start` does.
    pub fn prepared(&self, model: &Model, set: usize, mode: Mode) -> std::borrow::Cow<'a, Dataset> {
        let start = StartArgs {
            init: 0,
            rest_start: mode == Mode::FreeRun && self.config.rest_start,
        };
        start.prepare(model, &self.sets[set])
    }

    /// The model's metrics on `set` in `mode`, or `None` where its simulation diverged.
    pub fn score(&self, model: &Model, set: usize, mode: Mode) -> Result<Option<Metrics>> {
        let ds = self.prepared(model, set, mode);
        match model.evaluate(&ds, mode, 0) {
            Ok(m) => Ok(Some(m[0]).filter(|m| m.mse.is_finite())),
            Err(CoreError::Numerical(_)) => Ok(None),
            Err(e) => Err(e.into()),
        }
    }
}
