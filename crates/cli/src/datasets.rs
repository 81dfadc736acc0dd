//! `gimbal-sysid datasets`: the thesis's seven data sets measured on the twin.

use crate::plant::{write_run, PlantSel};
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use sysid_core::gimbal::datasets::{thesis_sets, FS};

#[derive(Args, Debug)]
pub struct DatasetsArgs {
    /// Folder (created if missing) to write sine5.csv ... step.csv into.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Base seed: set k draws its signal from seed*1000 + 10k and its noise from that + 1.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[command(flatten)]
    pub plant: PlantSel,
}

pub fn run(args: &DatasetsArgs) -> Result<()> {
    // Everything that can be refused is, before the folder is made: a refused run leaves
    // nothing behind.
    let sets = thesis_sets(&args.plant.params()?, args.seed)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("--out {}: cannot create the folder", args.out.display()))?;
    for set in sets {
        let path = args.out.join(format!("{}.csv", set.name));
        write_run(&path, &set.u, &set.run, FS, &[])?;
        outln!(
            "{:<12} {:>6} samples  {}",
            set.name,
            set.u.len(),
            path.display()
        );
    }
    Ok(())
}
