//! `gimbal-sysid export`: a model as C99 for the gimbal's electronics
//! ([`sysid_io::write_c`]).

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use std::path::PathBuf;
use sysid_io::{COptions, ModelFile};

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// The model file.
    #[arg(long, value_name = "FILE")]
    pub model: PathBuf,
    /// The language: c (C99).
    #[arg(long, value_enum, default_value = "c")]
    pub lang: Lang,
    /// The folder to write NAME.h and NAME.c into (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The prefix of every C name; default the model file's name.
    #[arg(long, value_name = "NAME")]
    pub prefix: Option<String>,
    /// The sample rate (Hz) the model runs at; default the rate of its training data.
    #[arg(long, value_name = "HZ", value_parser = crate::data_args::hertz, allow_negative_numbers = true)]
    pub fs: Option<f64>,
    /// The C type of the state, weights and arithmetic: f64 (outputs bit-identical to this
    /// program's) or f32 (within the tested bound the header states).
    #[arg(long, value_enum, default_value = "f64")]
    pub precision: Precision,
    /// Also export an online adaptation's update, as `adapt` runs it: rls (a network's
    /// output layer) or ekf (a physics or hybrid model's state and physical parameters;
    /// needs --noise). f64 only.
    #[arg(long, value_enum, value_name = "METHOD")]
    pub adapt: Option<crate::adapt::MethodArg>,
    #[command(flatten)]
    pub filter: crate::adapt::FilterArgs,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Precision {
    F64,
    F32,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Lang {
    C,
}

/// `name` as a C identifier: other characters become `_`, a leading digit gets `m_`.
pub fn identifier(name: &str) -> String {
    let mut id: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if !id.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_') {
        id.insert_str(0, "m_");
    }
    id
}

pub fn run(a: &ExportArgs) -> Result<()> {
    let file = ModelFile::load(&a.model)?;
    let trained_fs = file
        .provenance
        .as_ref()
        .and_then(|p| p.data.first())
        .map(|d| d.fs);
    let sample_rate = match (a.fs, trained_fs) {
        (Some(fs), _) | (None, Some(fs)) => fs,
        (None, None) => bail!(
            "{}: the model file names no training data to take the sample rate from; give --fs",
            a.model.display()
        ),
    };
    let stem = a
        .model
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "model".into());
    let prefix = a.prefix.clone().unwrap_or_else(|| identifier(&stem));
    let mut provenance = vec![format!(
        "from {} (written by gimbal-sysid {})",
        a.model.display(),
        file.program_version
    )];
    if let Some(p) = &file.provenance {
        for d in &p.data {
            provenance.push(format!(
                "trained on {} ({} samples at {} Hz{})",
                d.file,
                d.samples,
                d.fs,
                d.sha256
                    .as_deref()
                    .map(|h| format!(", sha256 {h}"))
                    .unwrap_or_default()
            ));
        }
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("--out {}", a.out.display()))?;
    let (precision, t) = match a.precision {
        Precision::F64 => (sysid_io::Precision::F64, "double"),
        Precision::F32 => (sysid_io::Precision::F32, "float"),
    };
    let opts = COptions {
        adapt: a.adapt.map(|m| a.filter.settings(m)),
        prefix,
        sample_rate,
        provenance,
        precision,
    };
    let (h, c) = sysid_io::write_c(&file.model, &opts, &a.out)?;
    let adapting = opts
        .adapt
        .as_ref()
        .map(|s| format!(", with the {} update", s.method.name()))
        .unwrap_or_default();
    outln!(
        "{} model as C99 in {t} at {sample_rate} Hz{adapting}: {} and {}",
        a.model.display(),
        h.display(),
        c.display()
    );
    Ok(())
}
