//! Models from equations in C: the right-hand sides translated ([`super::expr`]), stepped
//! as gimbal-sysid steps them (the exact discretisation where affine, computed here;
//! classical Runge-Kutta otherwise), with the network term as the hybrid's.

use super::expr::to_c;
use super::net::{activations_c, network_c};
use super::{COptions, Gen, Precision};
use crate::error::IoError;
use std::fmt::Write as _;
use sysid_core::equations::EquationModel;

impl Gen {
    pub(super) fn equations(&mut self, m: &EquationModel, opts: &COptions) -> Result<(), IoError> {
        if self.r.precision != Precision::F64 {
            return Err(IoError::Export(
                "a model from equations exports in f64 only".into(),
            ));
        }
        let eq = m.equations();
        let d = m.discretised(opts.sample_rate).ok_or_else(|| {
            IoError::Export("the model's trained parameters leave their bounds".into())
        })?;
        let (nx, nu, ny) = (eq.states.len(), eq.inputs.len(), eq.outputs.len());
        let r = &self.r;
        let num = |v: f64| r.num(v);
        // Names as C reads them in `rates` (states x, inputs u, the term t), `start` (the
        // record's first inputs u and measured outputs y) and `output` (states x).
        let lookup = |name: &str| -> Option<String> {
            if let Some(k) = eq.states.iter().position(|s| s.name == name) {
                return Some(format!("x[{k}]"));
            }
            if let Some(k) = eq.inputs.iter().position(|s| s.name == name) {
                return Some(format!("u[{k}]"));
            }
            if let Some(k) = eq.outputs.iter().position(|s| s.name == name) {
                return Some(format!("y[{k}]"));
            }
            if eq.network.as_ref().is_some_and(|t| t.name == name) {
                return Some("t".into());
            }
            let k = eq.parameters.iter().position(|p| p.name == name)?;
            Some(r.num(d.values[k]))
        };
        let translate = |what: &str, text: &str| {
            to_c(text, &lookup, &num).map_err(|e| IoError::Export(format!("{what}: {e}")))
        };
        let reads_data = m.starts_from_data();
        let window = usize::from(reads_data);
        let (p, up) = (self.p.clone(), self.p.to_ascii_uppercase());
        let t = r.t();
        let mut details = vec![format!(
            "`{}` from equations: {} state(s), {} input(s), {} output(s)",
            eq.name, nx, nu, ny
        )];
        details.push(match &d.zoh {
            Some(_) => format!(
                "affine: discretised exactly (zero-order hold) at {} Hz",
                opts.sample_rate
            ),
            None => format!(
                "stepped by {} classical Runge-Kutta step(s) per sample at {} Hz",
                eq.substeps, opts.sample_rate
            ),
        });
        if let Some(term) = &eq.network {
            details.push(format!(
                "network term {} = {} (net(z) - net(z_anchor)) {}, held over each sample, z = scaled {}",
                term.name,
                r.num(term.scale),
                term.unit,
                term.features.join(", ")
            ));
        }
        details.push(if reads_data {
            "init starts the states from the first sample of the window".into()
        } else {
            "starts from the equations' start values".into()
        });
        let state = format!(
            "#define {up}_N_INPUTS {nu}\n#define {up}_N_OUTPUTS {ny}\n/* Samples init reads to start the states. */\n#define {up}_WINDOW {window}\n\ntypedef struct {{\n    {t} x[{nx}];\n}} {p}_state;\n"
        );
        let mut c = String::new();
        // The network term, as `EquationModel` computes it.
        let term = match (&m.spec().network, &eq.network) {
            (Some(net), Some(term)) => {
                activations_c(&mut c, r, &[&net.topology]);
                network_c(&mut c, r, "network", &net.topology, &d.weights);
                let mut z = String::new();
                for (i, (f, s)) in term.features.iter().zip(&net.feature_scaling).enumerate() {
                    let value = lookup(f).ok_or_else(|| {
                        IoError::Export(format!("network feature `{f}` is not a state or an input"))
                    })?;
                    let _ = writeln!(
                        z,
                        "    z[{i}] = ({value} - {}) * {};",
                        r.num(s.center()),
                        r.num(s.gain())
                    );
                }
                let _ = writeln!(
                    c,
                    "\n/* The network term of this sample, from the state and the input. */\nstatic {t} term(const {t} *x, const {t} *u) {{\n    {t} z[{}], out[1];\n    (void)x;\n    (void)u;\n{z}    network(z, out);\n    return {} * (out[0] - {});\n}}",
                    term.features.len(),
                    r.num(term.scale),
                    r.num(d.anchor)
                );
                "term(s->x, u)".to_string()
            }
            _ => "0.0".to_string(),
        };
        let mut outputs = String::new();
        for (k, o) in eq.outputs.iter().enumerate() {
            let _ = writeln!(
                outputs,
                "    y[{k}] = {};",
                translate(&format!("output {}", o.name), &o.equation)?
            );
        }
        let mut starts = String::new();
        for (k, s) in eq.states.iter().enumerate() {
            let _ = writeln!(
                starts,
                "    s->x[{k}] = {};",
                translate(&format!("start of {}", s.name), &s.start)?
            );
        }
        let advance = match &d.zoh {
            Some((phi, gamma)) => {
                let nd = nu + 2;
                let _ = write!(
                    c,
                    "\n{}{}\n/* x+ = PHI x + GAMMA [u, t, 1], each sum from -0.0 as gimbal-sysid sums it. */\nstatic void advance(const {t} *x, const {t} *u, {t} t, {t} *next) {{\n    {t} held[{nd}];\n    int i, k;\n    for (k = 0; k < {nu}; k++) held[k] = u[k];\n    held[{nu}] = t;\n    held[{}] = 1.0;\n    for (i = 0; i < {nx}; i++) {{\n        {t} lin = -0.0, in = -0.0;\n        for (k = 0; k < {nx}; k++) lin += PHI[i][k] * x[k];\n        for (k = 0; k < {nd}; k++) in += GAMMA[i][k] * held[k];\n        next[i] = lin + in;\n    }}\n}}\n",
                    r.matrix("PHI", phi, nx),
                    r.matrix("GAMMA", gamma, nd),
                    nu + 1
                );
                "advance(s->x, u, t, next)"
            }
            None => {
                let mut rates = String::new();
                for (k, s) in eq.states.iter().enumerate() {
                    let _ = writeln!(
                        rates,
                        "    dx[{k}] = {};",
                        translate(&format!("derivative of {}", s.name), &s.derivative)?
                    );
                }
                let h = 1.0 / opts.sample_rate / eq.substeps as f64;
                let _ = write!(
                    c,
                    "\n/* dx/dt at the state x, inputs u and network term t. */\nstatic void rates(const {t} *x, const {t} *u, {t} t, {t} *dx) {{\n    (void)x;\n    (void)u;\n    (void)t;\n{rates}}}\n\n/* Classical Runge-Kutta over the sample, as gimbal-sysid steps it. */\nstatic void advance(const {t} *x0, const {t} *u, {t} t, {t} *next) {{\n    static const {t} STAGE[4] = {{0.0, 0.5, 0.5, 1.0}};\n    const {t} h = {};\n    {t} x[{nx}], xs[{nx}], k[4][{nx}];\n    int n, st, i;\n    memcpy(x, x0, sizeof x);\n    for (n = 0; n < {}; n++) {{\n        for (st = 0; st < 4; st++) {{\n            {t} a = STAGE[st] * h;\n            for (i = 0; i < {nx}; i++) xs[i] = st == 0 ? x[i] : x[i] + a * k[st - 1][i];\n            rates(xs, u, t, k[st]);\n        }}\n        for (i = 0; i < {nx}; i++) x[i] += h / 6.0 * (1.0 * k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + 1.0 * k[3][i]);\n    }}\n    memcpy(next, x, sizeof x);\n}}\n",
                    r.num(h),
                    eq.substeps
                );
                "advance(s->x, u, t, next)"
            }
        };
        let _ = write!(
            c,
            r#"
/* The outputs at the state x. */
static void output(const {t} *x, {t} *y) {{
    (void)x;
{outputs}}}

/* The start state from the record's first inputs u and measured outputs y. */
static void start({p}_state *s, const {t} *u, const {t} *y) {{
    (void)u;
    (void)y;
{starts}}}

void {p}_reset({p}_state *s) {{
    static const {t} zero[{zeros}] = {{0.0}};
    start(s, zero, zero);
}}

void {p}_step({p}_state *s, const {t} *u, {t} *y) {{
    {t} next[{nx}], t = {term};
    output(s->x, y);
    {advance};
    memcpy(s->x, next, sizeof next);
}}

void {p}_init({p}_state *s, const {t} *u_window, const {t} *y_window) {{
    {init}
}}

/* An output-error model: its prediction is its simulation. */
void {p}_predict({p}_state *s, const {t} *u, const {t} *y_measured, {t} *y) {{
    (void)y_measured;
    {p}_step(s, u, y);
}}
"#,
            zeros = nu.max(ny),
            init = if reads_data {
                // Window 1: channel c's sample is u_window[c]; the state then steps past it.
                format!("{t} y0[{ny}];\n    start(s, u_window, y_window);\n    {p}_step(s, u_window, y0);")
            } else {
                format!("(void)u_window;\n    (void)y_window;\n    {p}_reset(s);")
            },
        );
        self.head(
            &format!("model `{}` from equations", eq.name),
            &details,
            opts,
            &state,
        );
        self.source.push_str(&c);
        Ok(())
    }
}
