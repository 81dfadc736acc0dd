//! A model as C99 for the gimbal's electronics: `NAME.h` and `NAME.c`, no malloc, no
//! globals beyond `const` data, a state struct of static size.
//!
//! The C code computes what the Rust inference computes, operation for operation: the same
//! constants (written as the shortest decimal that reads back to the same `f64`), the same
//! order of sums (a dot product starts at `-0.0` and adds left to right, as Rust's `sum`),
//! and the activations by the same algorithms as `sysid_core::net` (its branch-free `exp`
//! and `tanh`, not libm's). Compiled as ISO C99 on x86-64 no multiply-add is contracted, so
//! the `f64` outputs are bit-identical (tested in `crates/io/tests/c_export.rs`).

mod gimbal;
mod narx;
mod net;

use crate::error::IoError;
use std::fmt::Write as _;
use std::path::Path;
use sysid_core::Model;

/// What to export.
#[derive(Debug, Clone, PartialEq)]
pub struct COptions {
    /// The prefix of every name (`NAME_step`), a C identifier.
    pub prefix: String,
    /// The sample rate (Hz) the model runs at; a physics model is discretised at it.
    pub sample_rate: f64,
    /// Provenance lines for the header (what it was trained on, when, by what).
    pub provenance: Vec<String>,
}

/// The header and the source of `model`.
pub fn c_files(model: &Model, opts: &COptions) -> Result<(String, String), IoError> {
    let ok = !opts.prefix.is_empty()
        && opts.prefix.len() <= 64
        && opts
            .prefix
            .starts_with(|c: char| c.is_ascii_alphabetic() || c == '_')
        && opts
            .prefix
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_');
    if !ok {
        return Err(IoError::Export(format!(
            "prefix `{}`: a C identifier (letters, digits, `_`, not starting with a digit, at most 64)",
            opts.prefix
        )));
    }
    if !(opts.sample_rate.is_finite() && opts.sample_rate > 0.0) {
        return Err(IoError::Export(format!(
            "sample rate {}: must be positive",
            opts.sample_rate
        )));
    }
    let mut g = Gen::new(&opts.prefix);
    match model {
        Model::Neural(m) => g.neural(m, opts),
        Model::Physics(m) => g.physics(m.params(), opts),
        Model::Hybrid(h) => g.hybrid(h, opts)?,
        Model::NeuralSs(_) => {
            return Err(IoError::Export(
                "C export of neural state-space models is not available yet; networks (ff, ftdnn, narx, narx-sp), physics and hybrid models export"
                    .into(),
            ))
        }
    }
    Ok((g.header, g.source))
}

/// Writes `DIR/NAME.h` and `DIR/NAME.c` atomically; their paths.
pub fn write_c(
    model: &Model,
    opts: &COptions,
    dir: &Path,
) -> Result<(std::path::PathBuf, std::path::PathBuf), IoError> {
    let (h, c) = c_files(model, opts)?;
    let hp = dir.join(format!("{}.h", opts.prefix));
    let cp = dir.join(format!("{}.c", opts.prefix));
    crate::atomic_write(&hp, |w| w.write_all(h.as_bytes()))?;
    crate::atomic_write(&cp, |w| w.write_all(c.as_bytes()))?;
    Ok((hp, cp))
}

/// A double constant as C reads it back bit for bit: Rust's shortest round-trip form.
fn num(v: f64) -> String {
    let s = format!("{v:?}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

fn list(values: impl IntoIterator<Item = f64>) -> String {
    values.into_iter().map(num).collect::<Vec<_>>().join(", ")
}

struct Gen {
    p: String,
    header: String,
    source: String,
}

impl Gen {
    fn new(prefix: &str) -> Gen {
        Gen {
            p: prefix.to_string(),
            header: String::new(),
            source: String::new(),
        }
    }

    /// The header's opening: what the model is, its units and provenance, the API.
    fn head(&mut self, what: &str, details: &[String], opts: &COptions, state: &str) {
        let p = &self.p;
        let up = p.to_ascii_uppercase();
        let mut h = String::new();
        let _ = writeln!(
            h,
            "/* {p}.h: {what}, exported by gimbal-sysid {}.",
            env!("CARGO_PKG_VERSION")
        );
        for line in details.iter().chain(&opts.provenance) {
            let _ = writeln!(h, " * {line}");
        }
        let _ = writeln!(
            h,
            " * Sample rate {} Hz ({} us a sample); inputs and outputs in the units of the data it\n * was trained on (the gimbal: input V, output rad/s). C99, no malloc, no globals beyond\n * const data; the f64 outputs equal gimbal-sysid's own, bit for bit.\n *\n * {p}_reset(s)            the rest state (inputs and outputs 0)\n * {p}_init(s, u, y)       from a measured window of {up}_WINDOW samples per channel,\n *                         oldest first, channel after channel: u[c * {up}_WINDOW + i]\n * {p}_step(s, u, y)       free run: y = the model's output for input u; fed back\n * {p}_predict(s, u, ym, y) one step ahead: y from the measured past; then ym (the\n *                         measured output of this sample) enters the past\n */",
            opts.sample_rate,
            1e6 / opts.sample_rate
        );
        let _ = writeln!(h, "#ifndef {up}_H\n#define {up}_H\n");
        let _ = writeln!(h, "#define {up}_SAMPLE_RATE {}", num(opts.sample_rate));
        self.header = h;
        self.header.push_str(state);
        let _ = writeln!(
            self.header,
            "\nvoid {p}_reset({p}_state *s);\nvoid {p}_init({p}_state *s, const double *u_window, const double *y_window);\nvoid {p}_step({p}_state *s, const double *u, double *y);\nvoid {p}_predict({p}_state *s, const double *u, const double *y_measured, double *y);\n\n#endif"
        );
        self.source = format!(
            "/* {p}.c: see {p}.h. */\n#include \"{p}.h\"\n#include <math.h>\n#include <stdint.h>\n#include <string.h>\n"
        );
    }
}
