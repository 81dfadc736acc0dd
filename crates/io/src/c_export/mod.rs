//! A model as C99 for the gimbal's electronics: `NAME.h` and `NAME.c`, no malloc, no
//! globals beyond `const` data, a state struct of static size.
//!
//! The C code computes what the Rust inference computes, operation for operation: the same
//! constants (written as the shortest decimal that reads back to the same `f64`), the same
//! order of sums (a dot product starts at `-0.0` and adds left to right, as Rust's `sum`),
//! and the activations by the same algorithms as `sysid_core::net` (its branch-free `exp`
//! and `tanh`, not libm's). Compiled as ISO C99 on x86-64 no multiply-add is contracted, so
//! the `f64` outputs are bit-identical (tested in `crates/io/tests/c_export.rs`).
//!
//! [`Precision::F32`] writes the same operations in `float` (constants the nearest `f32`,
//! literals with `f`, `fabsf`, the `exp` and `tanh` algorithms in float; a state model's
//! transition matrix as `M - I`, see `Real::transition`), for electronics without a
//! double-precision unit; its outputs keep their family's [`F32Bound`].

mod adapt;
mod equations;
mod expr;
mod gimbal;
mod narx;
mod net;
mod neural_ss;

use crate::error::IoError;
use std::cell::Cell;
use std::fmt::Write as _;
use std::path::Path;
use sysid_core::adapt::{AdaptSettings, Method};
use sysid_core::scaling::MinMax;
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
    /// The C type of the state, the constants and the arithmetic.
    pub precision: Precision,
    /// Also the update of an online adaptation (rls, ekf; f64 only).
    pub adapt: Option<AdaptSettings>,
}

/// The tested accuracy of a [`Precision::F32`] export: the largest difference of its
/// outputs from the f64 inference's, as a fraction of the f64 output's RMS, over 100 000
/// samples of a twin record (`crates/io/tests/c_export.rs`). Relative to the RMS because
/// float rounds relative to the size of what it carries, whatever the unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct F32Bound {
    /// One step ahead (`NAME_predict`).
    pub one_step: f64,
    /// Free run (`NAME_step`).
    pub free_run: f64,
}

impl F32Bound {
    /// The bound of `model`'s family, set above the largest difference measured on the
    /// test's models (in brackets):
    /// - networks (ff, ftdnn, narx, narx-sp): one step 2e-6 (4.7e-7), free run 3e-5 (8.8e-6);
    /// - physics and hybrid, whose prediction is their simulation: 3e-5 (1.0e-5) for both;
    /// - neural state-space: one step 1e-4 (2.6e-5), free run 1.5e-4 (4.4e-5).
    ///
    /// Rounding errors ride the lightly damped poles, so a longer free run may drift
    /// further; and a free run that rounding the inputs to float already moves beyond the
    /// bound in f64 (a chaotic model, as the test's unregularised neural state-space model,
    /// moved by 2.5 times its RMS) cannot be followed in float at all.
    pub fn of(model: &Model) -> F32Bound {
        let (one_step, free_run) = match model {
            Model::Neural(_) => (2e-6, 3e-5),
            Model::Physics(_) | Model::Hybrid(_) | Model::Equations(_) => (3e-5, 3e-5),
            Model::NeuralSs(_) => (1e-4, 1.5e-4),
        };
        F32Bound { one_step, free_run }
    }
}

/// The C type the exported code computes in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Precision {
    /// `double`: the outputs equal gimbal-sysid's own, bit for bit.
    #[default]
    F64,
    /// `float`, for electronics without a double-precision unit: the same operations in
    /// single precision.
    F32,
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
    let mut g = Gen::new(&opts.prefix, opts.precision, model);
    match model {
        Model::Neural(m) => g.neural(m, opts),
        Model::Physics(m) => g.physics(m.params(), opts),
        Model::Hybrid(h) => g.hybrid(h, opts)?,
        Model::NeuralSs(m) => g.neural_ss(m, opts),
        Model::Equations(m) => g.equations(m, opts)?,
    }
    if let Some(a) = &opts.adapt {
        a.check().map_err(|e| IoError::Export(e.to_string()))?;
        if opts.precision != Precision::F64 {
            return Err(IoError::Export(
                "the adaptation updates export in f64 only: a covariance update in float loses its positive definiteness within seconds at 2500 Hz".into(),
            ));
        }
        match (a.method, model) {
            (Method::Rls, Model::Neural(m)) => g.rls(m, a.forgetting)?,
            (Method::Ekf, Model::Physics(_) | Model::Hybrid(_)) => {
                let noise = a.noise.ok_or_else(|| {
                    IoError::Export("the ekf export needs the measurement noise (--noise SD; `adapt` prints the estimate it used)".into())
                })?;
                let ekf = sysid_core::adapt::ekf(model, a, opts.sample_rate, noise)
                    .map_err(|e| IoError::Export(e.to_string()))?;
                g.ekf(&ekf)?
            }
            (method, _) => {
                return Err(IoError::Export(format!(
                    "{} does not export for this model: rls exports for a network (ff, ftdnn, narx, narx-sp), ekf for a physics or hybrid model",
                    method.name()
                )))
            }
        }
        let at = g
            .header
            .rfind("#endif")
            .expect("the header closes its guard");
        g.header.insert_str(
            at,
            &format!(
                "{}
",
                g.api
            ),
        );
    }
    if let Some(v) = g.r.lost.get() {
        return Err(IoError::Export(format!(
            "the model holds {v:e}, beyond the range of float: export it in f64"
        )));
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

/// How the code writes its numbers: the C type, the literals' suffix, the constants.
struct Real {
    precision: Precision,
    /// The first constant that a `float` cannot hold.
    lost: Cell<Option<f64>>,
}

impl Real {
    /// The C type.
    fn t(&self) -> &'static str {
        match self.precision {
            Precision::F64 => "double",
            Precision::F32 => "float",
        }
    }

    /// The suffix of a literal and of a math function (`1.0f`, `fabsf`).
    fn f(&self) -> &'static str {
        match self.precision {
            Precision::F64 => "",
            Precision::F32 => "f",
        }
    }

    /// A constant as C reads it back bit for bit: the shortest decimal that round-trips
    /// the `f64`, or the `f32` nearest to it.
    fn num(&self, v: f64) -> String {
        let s = match self.precision {
            Precision::F64 => format!("{v:?}"),
            Precision::F32 => {
                let x = v as f32;
                if x.is_infinite() && v.is_finite() && self.lost.get().is_none() {
                    self.lost.set(Some(v));
                }
                format!("{x:?}")
            }
        };
        let dot = if s.contains(['.', 'e']) { "" } else { ".0" };
        format!("{s}{dot}{}", self.f())
    }

    fn list(&self, values: impl IntoIterator<Item = f64>) -> String {
        values
            .into_iter()
            .map(|v| self.num(v))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// `static const T name[rows][cols] = {...};` from `values`, row-major.
    fn matrix(&self, name: &str, values: &[f64], cols: usize) -> String {
        let rows: Vec<String> = values
            .chunks(cols)
            .map(|row| format!("    {{{}}}", self.list(row.iter().copied())))
            .collect();
        format!(
            "static const {} {name}[{}][{cols}] = {{\n{}\n}};\n",
            self.t(),
            rows.len(),
            rows.join(",\n")
        )
    }

    /// `static const T name[n] = {...};`.
    fn vector(&self, name: &str, values: &[f64]) -> String {
        format!(
            "static const {} {name}[{}] = {{{}}};\n",
            self.t(),
            values.len(),
            self.list(values.iter().copied())
        )
    }

    /// `U_CENTER`, `U_GAIN`, `Y_CENTER`, `Y_GAIN`: `scaled = (value - CENTER) * GAIN`.
    fn scalings(&self, inputs: &[MinMax], outputs: &[MinMax]) -> String {
        let center = |v: &[MinMax]| v.iter().map(MinMax::center).collect::<Vec<_>>();
        let gain = |v: &[MinMax]| v.iter().map(MinMax::gain).collect::<Vec<_>>();
        [
            self.vector("U_CENTER", &center(inputs)),
            self.vector("U_GAIN", &gain(inputs)),
            self.vector("Y_CENTER", &center(outputs)),
            self.vector("Y_GAIN", &gain(outputs)),
        ]
        .concat()
    }

    /// A state-transition matrix (`n x n`, row-major) as the code stores it: in float
    /// `M - I`, the step adding `x` back ([`Real::next_state`]). A lightly damped pole lies
    /// near 1, where float's spacing (6e-8) is coarse against its distance to 1 (1e-5 for
    /// the gimbal's resonance): rounding `M` would move the pole; `M - I` keeps the distance.
    /// So the f32 free runs of the physics and neural state-space test models come 37 and
    /// 25 times closer to the f64 ones.
    fn transition(&self, m: &[f64], n: usize) -> Vec<f64> {
        let mut m = m.to_vec();
        if self.precision == Precision::F32 {
            for i in 0..n {
                m[i * n + i] -= 1.0;
            }
        }
        m
    }

    /// A C comment saying so where [`Real::transition`] stored `name - I`.
    fn transition_note(&self, name: &str) -> String {
        match self.precision {
            Precision::F64 => String::new(),
            Precision::F32 => format!(
                "/* {name} holds {name} - I, which keeps its poles' distance to 1 in float; the step adds x back. */\n"
            ),
        }
    }

    /// The next state's C expression from the current one, `x`, and `update`, the row of
    /// `transition(M) x + ...`.
    fn next_state(&self, x: &str, update: &str) -> String {
        match self.precision {
            Precision::F64 => update.to_string(),
            Precision::F32 => format!("{x} + ({update})"),
        }
    }
}

struct Gen {
    p: String,
    /// What the header says of the outputs' accuracy.
    accuracy: String,
    r: Real,
    /// Declarations of an adaptation update, for the header.
    api: String,
    header: String,
    source: String,
}

impl Gen {
    fn new(prefix: &str, precision: Precision, model: &Model) -> Gen {
        let accuracy = match precision {
            Precision::F64 => "the f64 outputs equal gimbal-sysid's own, bit for bit.".into(),
            Precision::F32 => {
                let b = F32Bound::of(model);
                format!("computed in float: the outputs differ from gimbal-sysid's f64 ones by\n * at most {:e} of their RMS one step ahead, {:e} in free run, as tested over 1e5\n * samples (a longer free run may drift further; a chaotic model's cannot be followed).", b.one_step, b.free_run)
            }
        };
        Gen {
            p: prefix.to_string(),
            accuracy,
            r: Real {
                precision,
                lost: Cell::new(None),
            },
            api: String::new(),
            header: String::new(),
            source: String::new(),
        }
    }

    /// The header's opening: what the model is, its units and provenance, the API.
    fn head(&mut self, what: &str, details: &[String], opts: &COptions, state: &str) {
        let p = &self.p;
        let up = p.to_ascii_uppercase();
        let t = self.r.t();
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
            " * Sample rate {} Hz ({} us a sample); inputs and outputs in the units of the data it\n * was trained on (the gimbal: input V, output rad/s). C99, no malloc, no globals beyond\n * const data; {}\n *\n * {p}_reset(s)            the rest state (inputs and outputs 0)\n * {p}_init(s, u, y)       from a measured window of {up}_WINDOW samples per channel,\n *                         oldest first, channel after channel: u[c * {up}_WINDOW + i]\n * {p}_step(s, u, y)       free run: y = the model's output for input u; fed back\n * {p}_predict(s, u, ym, y) one step ahead: y from the measured past; then ym (the\n *                         measured output of this sample) enters the past\n */",
            opts.sample_rate,
            1e6 / opts.sample_rate,
            self.accuracy
        );
        let _ = writeln!(h, "#ifndef {up}_H\n#define {up}_H\n");
        let _ = writeln!(
            h,
            "#define {up}_SAMPLE_RATE {}",
            self.r.num(opts.sample_rate)
        );
        self.header = h;
        self.header.push_str(state);
        let _ = writeln!(
            self.header,
            "\nvoid {p}_reset({p}_state *s);\nvoid {p}_init({p}_state *s, const {t} *u_window, const {t} *y_window);\nvoid {p}_step({p}_state *s, const {t} *u, {t} *y);\nvoid {p}_predict({p}_state *s, const {t} *u, const {t} *y_measured, {t} *y);\n\n#endif"
        );
        self.source = format!(
            "/* {p}.c: see {p}.h. */\n#include \"{p}.h\"\n#include <math.h>\n#include <stdint.h>\n#include <string.h>\n"
        );
    }
}
