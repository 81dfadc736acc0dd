//! The inputs of the seven thesis sets, shared by `twin` and `perf`.

use sysid_core::gimbal::datasets::{spec, FS, NAMES};

/// Every set's input voltage at [`FS`], signal seed 1.
pub fn thesis_inputs() -> Vec<Vec<f64>> {
    NAMES
        .iter()
        .map(|n| spec(n).unwrap().generate(FS, 1).unwrap())
        .collect()
}
