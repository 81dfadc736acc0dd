//! `gimbal-sysid select`: choose among training configurations on validation data only,
//! over several seeds, and score the test record once, for the chosen one.

use crate::data_args::{check_output_path, DataArgs, Record, StartArgs};
use crate::train::{self, Watch};
use crate::train_args::TrainArgs;
use anyhow::{anyhow, bail, Context, Result};
use clap::{Args, Parser};
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;
use sysid_core::optim::{Control, Progress};
use sysid_core::train::Outcome;
use sysid_core::{Mode, Model};
use sysid_io::ModelFile;

#[derive(Args, Debug)]
pub struct SelectArgs {
    /// The training data, as `train` reads it; `--range` selects the part trained on.
    #[command(flatten)]
    pub data: DataArgs,
    /// A configuration to compare, as NAME=FLAGS: the flags of `train` without the data,
    /// seed, output and start flags, which `select` gives (e.g. `narx3=--structure narx
    /// --hidden 3 --mode free-run`). Give it once per configuration.
    #[arg(long = "config", required = true, value_name = "NAME=FLAGS")]
    pub configs: Vec<String>,
    /// The validation data that decides: a sample range START:END of the first --data file
    /// (outside --range), or a file read with the same column flags. Every model is scored
    /// on it free-run.
    #[arg(
        long,
        value_name = "FILE|START:END",
        required_unless_present = "folds",
        conflicts_with = "folds"
    )]
    pub holdout: Option<String>,
    /// Instead of one hold-out, leave one block out: the first --data record (its --range)
    /// is cut into K consecutive blocks, and each configuration and seed is trained K
    /// times, each time on the record without one block (the parts before and after it as
    /// records of their own) and scored free-run on that block. Its validation error is the
    /// root mean square over the K blocks. Needs --refit (the models tested are trained
    /// once more on the whole).
    #[arg(long, value_name = "K", requires = "refit", value_parser = clap::value_parser!(u64).range(2..=20))]
    pub folds: Option<u64>,
    /// Seeds: each configuration is trained once from each (with --trials N, from seeds
    /// S to S+N-1; keep the seeds N apart for disjoint trials). At least 5.
    #[arg(long, value_delimiter = ',', default_value = "1,4,7,10,13")]
    pub seeds: Vec<u64>,
    /// The test record, scored once, after the choice, with the chosen configuration's
    /// models only (read with the same column flags).
    #[arg(long, value_name = "FILE")]
    pub test: Option<PathBuf>,
    /// Samples of the test record to score, START:END; give it once per test (Silverbox:
    /// the arrow and the multisine). Default: the whole record.
    #[arg(long, value_name = "START:END", requires = "test")]
    pub test_range: Vec<String>,
    /// How every model starts on the validation and test data (and trains: --init is the
    /// neural state-space encoder's window, --rest-start the records' start at rest).
    #[command(flatten)]
    pub start: StartArgs,
    /// After the choice, train the chosen configuration again from every seed on this
    /// range of the --data files (e.g. the training part and the hold-out together), and
    /// test those models instead. The choice itself is made as without it.
    #[arg(long, value_name = "START:END")]
    pub refit: Option<String>,
    /// Writes the chosen configuration's model with the lowest validation error (with
    /// --refit: the refitted model from that seed).
    #[arg(short, long, value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// Print the result as JSON instead of tables.
    #[arg(long)]
    pub json: bool,
}

/// One configuration's trainings.
#[derive(Serialize)]
struct Candidate {
    name: String,
    flags: String,
    /// Free-run validation RMSE per seed (None: the free run diverged).
    validation: Vec<Option<f64>>,
    median: f64,
    #[serde(skip)]
    outcomes: Vec<Outcome>,
    #[serde(skip)]
    args: TrainArgs,
}

#[derive(Serialize)]
struct Selection<'a> {
    seeds: &'a [u64],
    candidates: &'a [Candidate],
    chosen: &'a str,
    /// The range the chosen configuration was trained on again before the test, if any.
    refit: Option<&'a str>,
    /// Free-run test RMSE of the chosen configuration per seed, for each test range (none
    /// without a test record).
    test: Vec<TestScore>,
}

#[derive(Serialize)]
struct TestScore {
    /// The test range, START:END (None: the whole record).
    range: Option<String>,
    rmse: Vec<Option<f64>>,
}

/// `train`'s flags, parsed on their own.
#[derive(Parser)]
#[command(no_binary_name = true)]
struct ConfigFlags {
    #[command(flatten)]
    train: TrainArgs,
}

pub fn run(args: &SelectArgs) -> Result<()> {
    if args.seeds.len() < 5 {
        bail!("--seeds: give at least 5 seeds, so that a median and a spread mean something");
    }
    if let Some(out) = &args.output {
        check_output_path(
            out,
            &args
                .data
                .data
                .iter()
                .map(|p| p.as_path())
                .collect::<Vec<_>>(),
        )?;
    }
    // clap takes exactly one of --holdout and --folds.
    let holdout = match (&args.holdout, args.folds) {
        (_, Some(k)) => Validation::Folds(k as usize),
        (Some(h), None) => Validation::Holdout(args.data.load_validation(h)?),
        (None, None) => bail!("give --holdout or --folds"),
    };
    let ranges: Vec<Option<&str>> = match args.test_range.as_slice() {
        [] => vec![None],
        r => r.iter().map(|r| Some(r.as_str())).collect(),
    };
    // Read (and so checked) before any training, scored only after the choice.
    let tests = match &args.test {
        Some(t) => ranges
            .iter()
            .map(|r| Ok((*r, args.data.load_part(t, *r, "--test-range")?)))
            .collect::<Result<Vec<_>>>()?,
        None => Vec::new(),
    };
    // Loaded once: every configuration and seed trains on the same records.
    let records = args.data.load()?;
    let mut candidates = args
        .configs
        .iter()
        .map(|c| candidate(args, c))
        .collect::<Result<Vec<_>>>()?;
    for c in &mut candidates {
        for &seed in &args.seeds {
            c.args.seed = seed;
            let started = Instant::now();
            let fit = |records: &[Record]| {
                train::fit(&c.args, records, None, &mut Silent)
                    .with_context(|| format!("--config {}, seed {seed}", c.name))
                    .map(|f| f.outcome)
            };
            let (rmse, outcome) = match &holdout {
                Validation::Holdout(h) => {
                    let outcome = fit(&records)?;
                    (score(&outcome.model, h, &args.start), Some(outcome))
                }
                Validation::Folds(k) => {
                    let mut squares = Some(0.0);
                    for fold in 0..*k {
                        let (rest, block) = leave_out(&records, fold, *k)?;
                        let model = fit(&rest)?.model;
                        let rmse = score(&model, &block, &args.start);
                        squares = squares.zip(rmse).map(|(s, r)| s + r * r);
                    }
                    (squares.map(|s| (s / *k as f64).sqrt()), None)
                }
            };
            eprintln!(
                "select: {} seed {seed}: validation RMSE {} ({:.2} s)",
                c.name,
                shown(rmse),
                started.elapsed().as_secs_f64()
            );
            c.validation.push(rmse);
            c.outcomes.extend(outcome);
        }
        c.median = median(&c.validation);
    }
    // The lowest median validation error, the first of equals.
    let chosen = (0..candidates.len())
        .min_by(|&a, &b| candidates[a].median.total_cmp(&candidates[b].median))
        .expect("at least one configuration");
    let best = &candidates[chosen];
    if best.median.is_infinite() {
        bail!("every configuration diverged on the validation data in most seeds");
    }
    let refitted = match &args.refit {
        Some(range) => {
            let mut again = best.args.clone();
            again.data.range = Some(range.clone());
            let records = again.data.load()?;
            args.seeds
                .iter()
                .map(|&seed| {
                    again.seed = seed;
                    let outcome = train::fit(&again, &records, None, &mut Silent)
                        .with_context(|| format!("--refit {range}, seed {seed}"))?
                        .outcome;
                    eprintln!("select: {} refitted on {range}, seed {seed}", best.name);
                    Ok(outcome)
                })
                .collect::<Result<Vec<_>>>()?
        }
        None => Vec::new(),
    };
    let tested = if args.refit.is_some() {
        &refitted
    } else {
        &best.outcomes
    };
    let test_rmse: Vec<TestScore> = tests
        .iter()
        .map(|(range, record)| TestScore {
            range: range.map(str::to_string),
            rmse: tested
                .iter()
                .map(|o| score(&o.model, record, &args.start))
                .collect(),
        })
        .collect();
    if let Some(out) = &args.output {
        let validation = |i: usize| best.validation[i].unwrap_or(f64::INFINITY);
        let kept = (0..best.outcomes.len())
            .min_by(|&a, &b| validation(a).total_cmp(&validation(b)))
            .expect("at least 5 seeds");
        let outcome = &tested[kept];
        ModelFile::new(outcome.model.clone(), Some(outcome.provenance.clone())).save(out)?;
    }
    let selection = Selection {
        seeds: &args.seeds,
        candidates: &candidates,
        chosen: &best.name,
        refit: args.refit.as_deref(),
        test: test_rmse,
    };
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&selection)?);
    } else {
        print_tables(&selection, args.test.as_deref(), &holdout);
    }
    if let Some(out) = &args.output {
        let written = format!(
            "model written to {} ({}, its lowest-validation seed)",
            out.display(),
            best.name
        );
        // The JSON stays the whole of stdout.
        if args.json {
            eprintln!("{written}");
        } else {
            outln!("{written}");
        }
    }
    Ok(())
}

/// The flags of `--config NAME=FLAGS`, with the data, start and seed flags of `select`.
fn candidate(args: &SelectArgs, text: &str) -> Result<Candidate> {
    let (name, flags) = text
        .split_once('=')
        .filter(|(n, _)| !n.trim().is_empty())
        .ok_or_else(|| anyhow!("--config {text}: give NAME=FLAGS, e.g. `narx3=--hidden 3`"))?;
    let words = shlex::split(flags)
        .ok_or_else(|| anyhow!("--config {name}: unbalanced quotes in `{flags}`"))?;
    let owned: Vec<String> = DataArgs::augment_args(clap::Command::new("data"))
        .get_arguments()
        .filter_map(|a| a.get_long().map(str::to_string))
        .chain(["seed", "output", "init", "rest-start", "validation"].map(String::from))
        .collect();
    if let Some(w) = words.iter().find(|w| {
        let flag = w.split('=').next().unwrap_or(w);
        *w == "-o"
            || flag
                .strip_prefix("--")
                .is_some_and(|f| owned.iter().any(|o| o == f))
    }) {
        bail!("--config {name}: `{w}` is given to select itself, once for every configuration");
    }
    let mut line = vec![
        "--data".to_string(),
        args.data.data[0].display().to_string(),
    ];
    line.extend(words);
    line.extend(["-o".to_string(), "unused.json".to_string()]);
    let mut train = ConfigFlags::try_parse_from(&line)
        .map_err(|e| anyhow!("--config {name}: {}", e.render().to_string().trim()))?
        .train;
    train.data = args.data.clone();
    train.init = args.start.init;
    train.rest_start = args.start.rest_start;
    train.quiet = true;
    Ok(Candidate {
        name: name.trim().to_string(),
        flags: flags.trim().to_string(),
        validation: Vec::new(),
        median: f64::NAN,
        outcomes: Vec::new(),
        args: train,
    })
}

/// What decides: one hold-out record, or blocks of the training record left out in turn.
enum Validation {
    Holdout(Record),
    Folds(usize),
}

/// The training records without block `fold` of `k` of the first one (the parts before and
/// after it, each a record; a part too short to train on is dropped), and that block.
fn leave_out(records: &[Record], fold: usize, k: usize) -> Result<(Vec<Record>, Record)> {
    let first = &records[0];
    let n = first.dataset.len();
    if n < 4 * k {
        bail!(
            "--folds {k}: {} has {n} samples, too few for {k} blocks",
            first.path.display()
        );
    }
    let (a, b) = (fold * n / k, (fold + 1) * n / k);
    let part = |range: std::ops::Range<usize>| -> Result<Record> {
        Ok(Record {
            path: first.path.clone(),
            dataset: first.dataset.slice(range)?,
        })
    };
    // Shorter than a block's tenth, a part is mostly a model's start, not data to fit.
    let enough = n / k / 10 + 1;
    let mut rest = Vec::new();
    for range in [0..a, b..n] {
        if range.len() >= enough {
            rest.push(part(range)?);
        }
    }
    rest.extend(records[1..].iter().cloned());
    Ok((rest, part(a..b)?))
}

/// Free-run RMSE of `model` on `record` (over all outputs), None where the run diverged.
fn score(model: &Model, record: &Record, start: &StartArgs) -> Option<f64> {
    let ds = start.prepare(model, &record.dataset);
    let metrics = model.evaluate(&ds, Mode::FreeRun, start.init).ok()?;
    let mse = metrics.iter().map(|m| m.mse).sum::<f64>() / metrics.len() as f64;
    mse.is_finite().then(|| mse.sqrt())
}

/// The median, a diverged run counting as infinitely bad.
fn median(values: &[Option<f64>]) -> f64 {
    let mut v: Vec<f64> = values.iter().map(|x| x.unwrap_or(f64::INFINITY)).collect();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

fn shown(v: Option<f64>) -> String {
    v.map_or("diverged".to_string(), |x| format!("{x:.4e}"))
}

fn spread(values: &[Option<f64>]) -> String {
    let finite: Vec<f64> = values.iter().flatten().copied().collect();
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let diverged = values.len() - finite.len();
    let middle = median(values);
    format!(
        "{} [{}, {}]{}",
        shown(middle.is_finite().then_some(middle)),
        shown(lo.is_finite().then_some(lo)),
        shown(hi.is_finite().then_some(hi)),
        if diverged > 0 {
            format!(", {diverged} diverged")
        } else {
            String::new()
        }
    )
}

fn print_tables(s: &Selection, test: Option<&std::path::Path>, holdout: &Validation) {
    let seeds: Vec<String> = s.seeds.iter().map(u64::to_string).collect();
    let on = match holdout {
        Validation::Holdout(h) => h.path.display().to_string(),
        Validation::Folds(k) => {
            format!("each of {k} blocks left out of the training record in turn (root mean square)")
        }
    };
    outln!(
        "validation: free-run RMSE on {on}, seeds {}",
        seeds.join(", ")
    );
    outln!("");
    outln!("| configuration | flags | median [lowest, highest] | chosen |");
    outln!("| --- | --- | --- | --- |");
    for c in s.candidates {
        outln!(
            "| {} | `{}` | {} | {} |",
            c.name,
            c.flags,
            spread(&c.validation),
            if c.name == s.chosen { "yes" } else { "" }
        );
    }
    if let Some(path) = test {
        outln!("");
        outln!(
            "test, scored once after the choice ({}, free-run RMSE):",
            s.chosen
        );
        for t in &s.test {
            outln!(
                "- {}{}: {}",
                path.display(),
                t.range
                    .as_deref()
                    .map(|r| format!(" {r}"))
                    .unwrap_or_default(),
                spread(&t.rmse)
            );
        }
    }
}

/// Training without a progress bar: select reports one line per training.
struct Silent;

impl Watch for Silent {
    fn observe(&mut self, _: &Progress) -> Control {
        Control::Continue
    }
    fn finish(&mut self) {}
}
