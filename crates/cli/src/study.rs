//! `gimbal-sysid study`: the thesis's four studies (the `sysid-study` library) with a
//! progress bar, the tables on stdout.

use crate::plant::PlantSel;
use anyhow::Result;
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use sysid_study::{StudyData, StudyOptions, StudyProgress};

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

/// The study's progress: a bar in a terminal, else a line per stage on stderr.
struct Bar {
    bar: ProgressBar,
    terminal: bool,
}

impl Bar {
    fn new(quiet: bool) -> Self {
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
        Bar { bar, terminal }
    }
}

impl StudyProgress for Bar {
    fn planned(&self, jobs: usize) {
        self.bar.set_length(jobs as u64);
    }
    fn stage(&self, number: usize, name: &str, jobs: usize) {
        let prefix = format!("stage {number}/4 {name}");
        if !self.terminal {
            eprintln!("{prefix}: {jobs} trainings");
        }
        self.bar.set_prefix(prefix);
    }
    fn message(&self, text: &str) {
        self.bar.set_message(text.to_string());
    }
    fn job_done(&self) {
        self.bar.inc(1);
    }
}

pub fn run(args: &StudyArgs) -> Result<()> {
    let bar = Bar::new(args.quiet);
    let study = run_study(args, &bar);
    bar.bar.finish_and_clear();
    print_study(&study?);
    Ok(())
}

/// The study `args` describe, `progress` seeing its stages and trainings.
pub fn run_study(args: &StudyArgs, progress: &dyn StudyProgress) -> Result<sysid_study::Study> {
    let data = match &args.data {
        Some(dir) => StudyData::Folder(dir.clone()),
        None => StudyData::Plant {
            params: Box::new(args.plant.params()?),
            label: match args.plant.plant.as_str() {
                "twin" => "the digital twin (docs/plant.toml)".to_string(),
                other => format!("the plant `{other}`"),
            },
        },
    };
    let options = StudyOptions {
        data,
        trials: args.trials,
        seed: args.seed,
        epochs: args.epochs,
        quick: args.quick,
        rest_start: args.rest_start,
        out: args.out.clone(),
    };
    let (trials, epochs) = options.effort()?;
    eprintln!(
        "study: {trials} trials, {epochs} epochs, report in {}",
        args.out.display()
    );
    sysid_study::run(&options, progress)
}

/// The study's tables and the files it wrote.
pub fn print_study(study: &sysid_study::Study) {
    out!("{}", study.tables_markdown());
    let files: Vec<String> = study
        .files
        .iter()
        .map(|f| f.display().to_string())
        .collect();
    outln!(
        "\nstudy done in {:.1} s: {}",
        study.wall_time_s,
        files.join(", ")
    );
}
