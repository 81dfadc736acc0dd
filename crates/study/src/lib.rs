//! The thesis's four studies as a library: on the digital twin or on a folder of the seven
//! data sets, with one-step and free-run figures side by side, the thesis's numbers beside
//! ours, figures, and a report (Markdown, HTML, results.json). The CLI's `study` and any
//! other front end call [`run`] and watch it through a [`StudyProgress`].
//!
//! [`figures`] draws data and models on data (time series, overlays, Bode, training
//! curves); the CLI's `plot` uses it too.

#![deny(missing_docs)]

pub mod control;
pub mod figures;
mod plan;
mod plots;
mod recommend;
mod report;
mod stages;
mod tables;

pub use report::{FORMAT, FORMAT_VERSION};
pub use tables::{Column, Kind, Part, Score, StudyTable, Value, EXPLODED_RATIO, PART_COLUMNS};

use anyhow::{Context, Result};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;
use sysid_core::gimbal::datasets::{thesis_sets, FS, NAMES};
use sysid_core::gimbal::identify::lab_physics;
use sysid_core::gimbal::{GimbalParams, TwinParams};
use sysid_core::optim::{Control, TrialReport};
use sysid_core::train::{self, Settings};
use sysid_core::{CoreError, Dataset, Metrics, Mode, Model, Prediction};
use sysid_io::{read_dataset, ReadOptions};

use plan::Spec;

/// Where the seven data sets come from.
#[derive(Debug, Clone)]
pub enum StudyData {
    /// Measured on a plant (the digital twin or a plant file's), named in the report.
    Plant {
        /// The plant's parameters.
        params: Box<TwinParams>,
        /// How the report names it.
        label: String,
    },
    /// Read from a folder holding `sine5.csv` ... `step.csv` (the layout `datasets` writes).
    Folder(PathBuf),
}

/// What to run.
#[derive(Debug, Clone)]
pub struct StudyOptions {
    /// The seven data sets.
    pub data: StudyData,
    /// Trials per network, each from fresh Nguyen-Widrow weights (the thesis ran 3).
    pub trials: usize,
    /// Seed of the twin's data sets and of the initial weights (trial i uses seed + i).
    pub seed: u64,
    /// Epochs per training (per phase in free-run training); the thesis ran 200.
    pub epochs: usize,
    /// A reduced study (1 trial, 10 epochs) for a quick look and the tests.
    pub quick: bool,
    /// With a folder: the records start at rest (always so for a plant's sets).
    pub rest_start: bool,
    /// Folder (created if missing) for report.md, report.html, results.json, figures/ and
    /// models/.
    pub out: PathBuf,
}

/// How a front end watches a study. Trainings run in parallel, so it is `Sync`.
pub trait StudyProgress: Sync {
    /// The study will run `jobs` trainings in all.
    fn planned(&self, jobs: usize);
    /// Stage `number` of 4, `name`, begins with `jobs` trainings.
    fn stage(&self, number: usize, name: &str, jobs: usize);
    /// What runs now, e.g. a training and its epoch.
    fn message(&self, text: &str);
    /// One training finished.
    fn job_done(&self);
}

/// A front end that watches nothing.
pub struct Silent;

impl StudyProgress for Silent {
    fn planned(&self, _: usize) {}
    fn stage(&self, _: usize, _: &str, _: usize) {}
    fn message(&self, _: &str) {}
    fn job_done(&self) {}
}

/// The settings a study ran with, as results.json records them.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Config {
    /// The data sets, in words.
    pub data: String,
    /// The seed.
    pub seed: u64,
    /// Trials per network.
    pub trials: usize,
    /// Epochs per training.
    pub epochs: usize,
    /// Whether this was the quick study.
    pub quick: bool,
    /// Whether the records start at rest.
    pub rest_start: bool,
    /// Threads of the training pool.
    pub threads: usize,
}

/// What a finished study gives back: its tables (every number is also in results.json)
/// and where it wrote the report.
#[derive(Debug, Clone)]
pub struct Study {
    /// The tables, in the report's order.
    pub tables: Vec<StudyTable>,
    /// Wall-clock seconds of the whole study.
    pub wall_time_s: f64,
    /// The report files written: report.md, report.html, results.json.
    pub files: Vec<PathBuf>,
}

impl Study {
    /// The tables as Markdown, each under its title, as a terminal shows them.
    pub fn tables_markdown(&self) -> String {
        let mut out = String::new();
        for t in &self.tables {
            out.push_str(&format!("\n{}\n", t.title));
            for (caption, part) in t.formatted(report::first_column(t)) {
                out.push_str(&format!("\n{caption}:\n\n{}", part.to_markdown()));
            }
        }
        out
    }
}

impl StudyOptions {
    /// The trials per network and epochs per training the study will run: the quick run's,
    /// or the options' once checked (1 to 100 trials, at least one epoch).
    pub fn effort(&self) -> Result<(usize, usize)> {
        anyhow::ensure!(
            (1..=100).contains(&self.trials),
            "--trials {}: must be between 1 and 100",
            self.trials
        );
        anyhow::ensure!(
            self.epochs >= 1,
            "--epochs {}: must be at least 1",
            self.epochs
        );
        Ok(if self.quick {
            (1, 10)
        } else {
            (self.trials, self.epochs)
        })
    }
}

/// Runs the four studies and writes the report into `options.out`.
pub fn run(options: &StudyOptions, progress: &dyn StudyProgress) -> Result<Study> {
    let started = Instant::now();
    let (trials, epochs) = options.effort()?;
    let (sets, source, lab_physics) = match &options.data {
        StudyData::Folder(dir) => (
            read_sets(dir)?,
            format!("the data sets in {}", dir.display()),
            None,
        ),
        StudyData::Plant { params, label } => {
            let sets = thesis_sets(params, options.seed)?
                .into_iter()
                .map(|s| Dataset::siso(s.name, FS, s.u, s.run.y))
                .collect::<sysid_core::Result<Vec<_>>>()?;
            // The plant's own lab tests give the physics the models start from.
            let physics =
                lab_physics(params, options.seed).context("the plant's torque and step tests")?;
            (
                sets,
                format!("{label}, data seed {}", options.seed),
                Some(physics),
            )
        }
    };
    // The data are read (or measured) before the report folder is made: a refused study
    // leaves nothing behind.
    let out = &options.out;
    std::fs::create_dir_all(out.join("figures"))
        .and_then(|()| std::fs::create_dir_all(out.join("models")))
        .with_context(|| format!("--out {}: cannot create the folder", out.display()))?;
    let config = Config {
        data: source,
        seed: options.seed,
        trials,
        epochs,
        quick: options.quick,
        rest_start: matches!(options.data, StudyData::Plant { .. }) || options.rest_start,
        threads: rayon::current_num_threads(),
    };
    let mut lab = Lab {
        sets: &sets,
        lab_physics,
        config: &config,
        trained: BTreeMap::new(),
        progress,
    };
    let results = stages::run_all(&mut lab)?;
    let files = report::write(out, &lab, &results, started)?;
    Ok(Study {
        tables: results.tables,
        wall_time_s: started.elapsed().as_secs_f64(),
        files,
    })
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
pub(crate) fn set_index(name: &str) -> usize {
    sysid_core::gimbal::datasets::set_index(name).unwrap_or(0)
}

/// One trained trial.
pub(crate) struct Trained {
    pub model: Model,
    pub report: TrialReport,
}

/// Which network, on which set, which trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) struct JobKey {
    pub spec: &'static str,
    pub set: usize,
    pub trial: usize,
}

/// The study's workshop: the data, every trained trial, the front end watching.
pub(crate) struct Lab<'a> {
    pub sets: &'a [Dataset],
    /// The physics identified by the plant's torque and step tests (`None` for data read
    /// from a folder, which has no torque test: the thesis's values stand in).
    pub lab_physics: Option<GimbalParams>,
    pub config: &'a Config,
    pub trained: BTreeMap<JobKey, Trained>,
    pub progress: &'a dyn StudyProgress,
}

impl<'a> Lab<'a> {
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
        self.progress.stage(number, name, todo.len());
        let done: Vec<(JobKey, Result<Trained>)> = todo
            .par_iter()
            .map(|&(spec, key)| {
                let trained = self.train_one(spec, key);
                self.progress.job_done();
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
            self.progress
                .message(&format!("{what}, epoch {}", p.epoch.epoch));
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
        let ds = &self.sets[set];
        if mode == Mode::FreeRun && self.config.rest_start {
            std::borrow::Cow::Owned(model.at_rest(ds, 0))
        } else {
            std::borrow::Cow::Borrowed(ds)
        }
    }

    /// The model's output on `set` in `mode` and its metrics, or `None` where its simulation
    /// diverged.
    pub fn simulate(
        &self,
        model: &Model,
        set: usize,
        mode: Mode,
    ) -> Result<Option<(Prediction, Metrics)>> {
        let ds = self.prepared(model, set, mode);
        match model.predict(&ds, mode, 0) {
            Ok(p) => {
                let m = p.metrics(&ds)[0];
                Ok(m.mse.is_finite().then_some((p, m)))
            }
            Err(CoreError::Numerical(_) | CoreError::Diverged { .. }) => Ok(None),
            Err(e) => Err(e.into()),
        }
    }

    /// How the model's run on `set` in `mode` went.
    pub fn score(&self, model: &Model, set: usize, mode: Mode) -> Result<Score> {
        Ok(self
            .simulate(model, set, mode)?
            .map_or(Score::Diverged, |(_, m)| Score::of(m)))
    }
}
