//! A model as C99 for the gimbal's electronics: `NAME.h` and `NAME.c`, no malloc, no
//! globals beyond `const` data, a state struct of static size.
//!
//! The C code computes what the Rust inference computes, operation for operation: the same
//! constants (written as the shortest decimal that reads back to the same `f64`), the same
//! order of sums (a dot product starts at `-0.0` and adds left to right, as Rust's `sum`),
//! and the activations by the same algorithms as `sysid_core::net` (its branch-free `exp`
//! and `tanh`, not libm's). Compiled as ISO C99 on x86-64 no multiply-add is contracted, so
//! the `f64` outputs are bit-identical (tested in `crates/io/tests/c_export.rs`).

use crate::error::IoError;
use std::fmt::Write as _;
use std::path::Path;
use sysid_core::gimbal::linear::{rest_state, Discrete, N_STATES, OUTPUT};
use sysid_core::gimbal::Hybrid;
use sysid_core::net::{Activation, Topology};
use sysid_core::{Model, NeuralModel};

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

/// The activations a network uses, its weights, and `static void network(x, out)`: the
/// forward pass of `sysid_core::net::forward`, sums in its order.
fn network_c(c: &mut String, t: &Topology, params: &[f64]) {
    // Only the functions used: an unused static function is a warning.
    let uses = |a: Activation| t.activations().contains(&a);
    if uses(Activation::Tanh) || uses(Activation::Logsig) {
        c.push_str(EXP_C);
    }
    if uses(Activation::Tanh) {
        c.push_str(TANH_C);
    }
    if uses(Activation::Logsig) {
        c.push_str(LOGISTIC_C);
    }
    let sizes = t.sizes();
    // Weights, layer by layer: row j holds output j's weights, then the biases.
    let mut at = 0;
    for (l, w) in sizes.windows(2).enumerate() {
        let (n_in, n_out) = (w[0], w[1]);
        let _ = writeln!(
            c,
            "static const double W{l}[{n_out}][{n_in}] = {{\n{}\n}};\nstatic const double B{l}[{n_out}] = {{{}}};",
            params[at..at + n_in * n_out]
                .chunks(n_in)
                .map(|r| format!("    {{{}}}", list(r.iter().copied())))
                .collect::<Vec<_>>()
                .join(",\n"),
            list(params[at + n_in * n_out..at + (n_in + 1) * n_out].iter().copied())
        );
        at += (n_in + 1) * n_out;
    }
    let _ = writeln!(c, "\n/* The network: x (scaled inputs) to out (scaled outputs). */\nstatic void network(const double *x, double *out) {{");
    for (l, w) in sizes.windows(2).enumerate() {
        let _ = writeln!(c, "    double a{l}[{}];", w[1]);
    }
    let _ = writeln!(c, "    int i, j;\n    double acc;");
    for (l, (w, act)) in sizes.windows(2).zip(t.activations()).enumerate() {
        let input = if l == 0 {
            "x".to_string()
        } else {
            format!("a{}", l - 1)
        };
        let f = match act {
            Activation::Linear => "",
            Activation::Tanh => "gs_tanh",
            Activation::Logsig => "gs_logistic",
        };
        let _ = writeln!(
            c,
            "    for (j = 0; j < {}; j++) {{\n        acc = -0.0;\n        for (i = 0; i < {}; i++) acc += W{l}[j][i] * {input}[i];\n        a{l}[j] = {f}(B{l}[j] + acc);\n    }}",
            w[1], w[0]
        );
    }
    let last = sizes.len() - 2;
    let _ = writeln!(
        c,
        "    for (j = 0; j < {}; j++) out[j] = a{last}[j];\n}}",
        sizes[sizes.len() - 1]
    );
}

/// `PHI`, `GAMMA`, `REST` and `linear_row`: row `i` of `Phi x + Gamma [u, 1]`, summed as
/// `Discrete::step` sums it.
fn linear_c(c: &mut String, d: &Discrete, rest: [f64; N_STATES]) {
    let rows = |v: &[f64], n: usize| {
        v.chunks(n)
            .map(|r| format!("    {{{}}}", list(r.iter().copied())))
            .collect::<Vec<_>>()
            .join(",\n")
    };
    let _ = writeln!(
        c,
        "\nstatic const double PHI[{N_STATES}][{N_STATES}] = {{\n{}\n}};\nstatic const double GAMMA[{N_STATES}][2] = {{\n{}\n}};\nstatic const double REST[{N_STATES}] = {{{}}};\n\nstatic double linear_row(const double *x, int i, double u) {{\n    double acc = -0.0;\n    int k;\n    for (k = 0; k < {N_STATES}; k++) acc += PHI[i][k] * x[k];\n    return acc + GAMMA[i][0] * u + GAMMA[i][1] * 1.0;\n}}",
        rows(&d.phi, N_STATES),
        rows(&d.gamma, 2),
        list(rest)
    );
}

struct Gen {
    p: String,
    header: String,
    source: String,
}

/// `e^x` for `x <= 0`, as `sysid_core::net::fastmath` computes it.
const EXP_C: &str = r#"
/* e^x for x <= 0, as sysid_core::net::fastmath: Cody-Waite reduction, Taylor series to
   degree 13, 2^k from the integer's bits. */
static double gs_exp_nonpositive(double x) {
    const double LN2_HI = 6.93147180369123816490e-1;
    const double LN2_LO = 1.90821492927058770002e-10;
    const double LOG2_E = 1.4426950408889634;
    const double SHIFT = 6755399441055744.0;
    static const double C[13] = {
        1.0 / 479001600.0, 1.0 / 39916800.0, 1.0 / 3628800.0, 1.0 / 362880.0,
        1.0 / 40320.0, 1.0 / 5040.0, 1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0,
        1.0 / 6.0, 0.5, 1.0, 1.0
    };
    double kd, k, r, p, scale;
    uint64_t bits;
    int i;
    if (x < -708.0) x = -708.0;
    kd = x * LOG2_E + SHIFT;
    memcpy(&bits, &kd, sizeof bits);
    k = kd - SHIFT;
    r = (x - k * LN2_HI) - k * LN2_LO;
    p = 1.0 / 6227020800.0;
    for (i = 0; i < 13; i++) p = p * r + C[i];
    bits = (bits + 1023u) << 52;
    memcpy(&scale, &bits, sizeof scale);
    return p * scale;
}
"#;

/// tanh, as `sysid_core::net::fastmath` computes it.
const TANH_C: &str = r#"
/* tanh(x): Cephes' rational form below |x| = 0.625, (1 - e^-2|x|) / (1 + e^-2|x|) beyond. */
static double gs_tanh(double x) {
    const double P0 = -9.64399179425052238628e-1, P1 = -9.92877231001918586564e1,
                 P2 = -1.61468768441708447952e3;
    const double Q0 = 1.12811678491632931402e2, Q1 = 2.23548839060100448583e3,
                 Q2 = 4.84406305325125486048e3;
    double ax = fabs(x), z = x * x;
    double p = ((P0 * z + P1) * z + P2) * z * x;
    double q = ((z + Q0) * z + Q1) * z + Q2;
    double t = gs_exp_nonpositive(-2.0 * ax);
    int small = ax < 0.625 || x != x;
    double r = small ? p / q : (1.0 - t) / (1.0 + t);
    return small ? x + r : copysign(r, x);
}
"#;

/// The logistic function, as `sysid_core::net::fastmath` computes it.
const LOGISTIC_C: &str = r#"
/* 1 / (1 + e^-x), through e^-|x|. */
static double gs_logistic(double x) {
    double t = gs_exp_nonpositive(-fabs(x));
    double num = x >= 0.0 ? 1.0 : t;
    return num / (1.0 + t);
}
"#;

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

    fn neural(&mut self, m: &NeuralModel, opts: &COptions) {
        let (p, up) = (self.p.clone(), self.p.to_ascii_uppercase());
        let s = m.structure();
        let t = m.topology();
        let (ni, no) = (s.n_inputs(), s.n_outputs());
        let u_lags = s.input_lags();
        let y_lags = s.output_lags();
        let u_depth = u_lags.last().map_or(1, |l| l + 1);
        let y_depth = y_lags.last().copied().unwrap_or(1).max(1);
        let sizes = t.sizes();
        let details =
            vec![
                format!(
                    "{} network {}, input lags {u_lags:?}, output lags {y_lags:?}",
                    s.kind(),
                    sizes
                        .iter()
                        .map(|n| n.to_string())
                        .collect::<Vec<_>>()
                        .join("-")
                ),
                format!(
                "activations {}; inputs and outputs scaled to [-1, 1] by the training data's range",
                t.activations().iter().map(|a| a.name()).collect::<Vec<_>>().join(", ")
            ),
            ];
        let state = format!(
            "#define {up}_N_INPUTS {ni}\n#define {up}_N_OUTPUTS {no}\n#define {up}_WINDOW {}\n\n/* Scaled past: u[c][k] is input c at lag k (k = 0 this sample), y[c][k] output c at lag k + 1. */\ntypedef struct {{\n    double u[{ni}][{u_depth}];\n    double y[{no}][{y_depth}];\n}} {p}_state;\n",
            s.max_lag()
        );
        self.head(&format!("{} model", s.kind()), &details, opts, &state);
        let c = &mut self.source;
        network_c(c, t, m.params());
        let scales = |v: &[sysid_core::scaling::MinMax]| {
            (
                list(v.iter().map(|s| s.center())),
                list(v.iter().map(|s| s.gain())),
            )
        };
        let (uc, ug) = scales(m.input_scaling());
        let (yc, yg) = scales(m.output_scaling());
        let _ = writeln!(
            c,
            "\nstatic const double U_CENTER[{ni}] = {{{uc}}}, U_GAIN[{ni}] = {{{ug}}};\nstatic const double Y_CENTER[{no}] = {{{yc}}}, Y_GAIN[{no}] = {{{yg}}};"
        );
        // Regressor, pushes, and the API.
        let mut reg = String::new();
        let mut k = 0;
        for ch in 0..ni {
            for &lag in u_lags {
                let _ = writeln!(reg, "    x[{k}] = s->u[{ch}][{lag}];");
                k += 1;
            }
        }
        for ch in 0..no {
            for &lag in y_lags {
                let _ = writeln!(reg, "    x[{k}] = s->y[{ch}][{}];", lag - 1);
                k += 1;
            }
        }
        let _ = writeln!(
            c,
            r#"
static void push_u({p}_state *s, const double *u) {{
    int c, k;
    for (c = 0; c < {ni}; c++) {{
        for (k = {u_depth} - 1; k > 0; k--) s->u[c][k] = s->u[c][k - 1];
        s->u[c][0] = (u[c] - U_CENTER[c]) * U_GAIN[c];
    }}
}}

/* out: scaled outputs of this sample, now the most recent past. */
static void push_y({p}_state *s, const double *scaled) {{
    int c, k;
    for (c = 0; c < {no}; c++) {{
        for (k = {y_depth} - 1; k > 0; k--) s->y[c][k] = s->y[c][k - 1];
        s->y[c][0] = scaled[c];
    }}
}}

/* The scaled output of this sample from the past (u already pushed). */
static void output({p}_state *s, double *out) {{
    double x[{nreg}];
{reg}    network(x, out);
}}

void {p}_reset({p}_state *s) {{
    double zero_u[{ni}], zero_y[{no}];
    int c, k;
    for (c = 0; c < {ni}; c++) zero_u[c] = 0.0;
    for (c = 0; c < {no}; c++) zero_y[c] = (0.0 - Y_CENTER[c]) * Y_GAIN[c];
    memset(s, 0, sizeof *s);
    for (k = 0; k < {u_depth}; k++) push_u(s, zero_u);
    for (k = 0; k < {y_depth}; k++) push_y(s, zero_y);
}}

void {p}_init({p}_state *s, const double *u_window, const double *y_window) {{
    double u[{ni}], y[{no}];
    int c, i;
    {p}_reset(s);
    for (i = 0; i < {up}_WINDOW; i++) {{
        for (c = 0; c < {ni}; c++) u[c] = u_window[c * {up}_WINDOW + i];
        for (c = 0; c < {no}; c++) y[c] = (y_window[c * {up}_WINDOW + i] - Y_CENTER[c]) * Y_GAIN[c];
        push_u(s, u);
        push_y(s, y);
    }}
}}

void {p}_step({p}_state *s, const double *u, double *y) {{
    double out[{no}];
    int c;
    push_u(s, u);
    output(s, out);
    for (c = 0; c < {no}; c++) y[c] = out[c] / Y_GAIN[c] + Y_CENTER[c];
    push_y(s, out);
}}

void {p}_predict({p}_state *s, const double *u, const double *y_measured, double *y) {{
    double out[{no}], meas[{no}];
    int c;
    push_u(s, u);
    output(s, out);
    for (c = 0; c < {no}; c++) {{
        y[c] = out[c] / Y_GAIN[c] + Y_CENTER[c];
        meas[c] = (y_measured[c] - Y_CENTER[c]) * Y_GAIN[c];
    }}
    push_y(s, meas);
}}"#,
            nreg = s.n_regressors().max(1),
        );
    }

    fn hybrid(&mut self, h: &Hybrid, opts: &COptions) -> Result<(), IoError> {
        let p = self.p.clone();
        let d = h.discretised(opts.sample_rate).ok_or_else(|| {
            IoError::Export("the hybrid's trained physical parameters are not physical".into())
        })?;
        let spec = h.spec();
        let features: Vec<&str> = spec.features.iter().map(|f| f.name()).collect();
        let details = vec![
            "the thesis's physics model with a network torque: x = [I, theta, omega, g, g'],".into(),
            format!(
                "x+ = Phi x + Gamma [u, 1] + gamma_T T, T = {} (net(z) - net(z_rest)) N m, z = scaled {}",
                num(spec.torque_scale),
                features.join(", ")
            ),
            format!("discretised at {} Hz; starts from rest", opts.sample_rate),
        ];
        // Without a network (a grey-box fit) the model is its physics alone.
        let torque = spec.topology.as_ref().map(|t| {
            let mut c = String::new();
            network_c(&mut c, t, &d.weights);
            let z: String = spec
                .features
                .iter()
                .zip(&spec.feature_scaling)
                .enumerate()
                .map(|(i, (f, sc))| {
                    let value = f
                        .state()
                        .map_or("u[0]".to_string(), |k| format!("s->x[{k}]"));
                    format!(
                        "    z[{i}] = ({value} - {}) * {};\n",
                        num(sc.center()),
                        num(sc.gain())
                    )
                })
                .collect();
            let _ = writeln!(
                c,
                "static const double TORQUE[{N_STATES}] = {{{}}};\n\n/* The network torque of this sample (N m), from the state and the input. */\nstatic double torque(const {p}_state *s, const double *u) {{\n    double z[{}], out[1];\n    (void)s;\n    (void)u;\n{z}    network(z, out);\n    return {} * (out[0] - {});\n}}",
                list(d.torque),
                spec.features.len(),
                num(spec.torque_scale),
                num(d.anchor)
            );
            c
        });
        self.gimbal_model("hybrid model", &details, opts, &d.model, d.rest, torque);
        Ok(())
    }

    fn physics(&mut self, params: &sysid_core::gimbal::GimbalParams, opts: &COptions) {
        let details = vec![
            "the thesis's traditional model: x = [I, theta, omega, g, g'], x+ = Phi x + Gamma [u, 1], y = g".into(),
            format!("discretised exactly (zero-order hold) at {} Hz; starts from rest (the bias torque's angle)", opts.sample_rate),
        ];
        let d = Discrete::new(params, opts.sample_rate);
        self.gimbal_model(
            "physics model",
            &details,
            opts,
            &d,
            rest_state(params),
            None,
        );
    }

    /// A model on the gimbal's five states: `x+ = Phi x + Gamma [u, 1]`, plus
    /// `TORQUE * torque(s, u)` where `torque` (C defining `TORQUE` and `torque`) is given;
    /// `y = g`, read before the update (as gimbal-sysid simulates), from rest.
    fn gimbal_model(
        &mut self,
        what: &str,
        details: &[String],
        opts: &COptions,
        d: &Discrete,
        rest: [f64; N_STATES],
        torque: Option<String>,
    ) {
        let (p, up) = (self.p.clone(), self.p.to_ascii_uppercase());
        let state = format!(
            "#define {up}_N_INPUTS 1\n#define {up}_N_OUTPUTS 1\n/* A state model needs no measured window; init starts it at rest. */\n#define {up}_WINDOW 0\n\ntypedef struct {{\n    double x[{N_STATES}];\n}} {p}_state;\n"
        );
        self.head(what, details, opts, &state);
        let c = &mut self.source;
        linear_c(c, d, rest);
        let (declare, update) = match &torque {
            Some(code) => {
                c.push_str(code);
                (
                    ", t = torque(s, u)",
                    "linear_row(s->x, i, u[0]) + TORQUE[i] * t",
                )
            }
            None => ("", "linear_row(s->x, i, u[0])"),
        };
        let _ = writeln!(
            c,
            r#"
void {p}_reset({p}_state *s) {{
    memcpy(s->x, REST, sizeof REST);
}}

void {p}_step({p}_state *s, const double *u, double *y) {{
    double next[{N_STATES}]{declare};
    int i;
    y[0] = s->x[{OUTPUT}];
    for (i = 0; i < {N_STATES}; i++) next[i] = {update};
    memcpy(s->x, next, sizeof next);
}}

void {p}_init({p}_state *s, const double *u_window, const double *y_window) {{
    (void)u_window;
    (void)y_window;
    {p}_reset(s);
}}

/* An output-error model: its prediction is its simulation. */
void {p}_predict({p}_state *s, const double *u, const double *y_measured, double *y) {{
    (void)y_measured;
    {p}_step(s, u, y);
}}"#
        );
    }
}
