//! The networks with lags: ff, ftdnn, narx and narx-sp.

use super::net::{activations_c, network_c};
use super::{COptions, Gen};
use std::fmt::Write as _;
use sysid_core::NeuralModel;

impl Gen {
    pub(super) fn neural(&mut self, m: &NeuralModel, opts: &COptions) {
        let (p, up) = (self.p.clone(), self.p.to_ascii_uppercase());
        let s = m.structure();
        let topo = m.topology();
        let (t, f) = (self.r.t(), self.r.f());
        let (ni, no) = (s.n_inputs(), s.n_outputs());
        let u_lags = s.input_lags();
        let y_lags = s.output_lags();
        let u_depth = u_lags.last().map_or(1, |l| l + 1);
        let y_depth = y_lags.last().copied().unwrap_or(1).max(1);
        let sizes = topo.sizes();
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
                topo.activations().iter().map(|a| a.name()).collect::<Vec<_>>().join(", ")
            ),
            ];
        let state = format!(
            "#define {up}_N_INPUTS {ni}\n#define {up}_N_OUTPUTS {no}\n#define {up}_WINDOW {}\n\n/* Scaled past: u[c][k] is input c at lag k (k = 0 this sample), y[c][k] output c at lag k + 1. */\ntypedef struct {{\n    {t} u[{ni}][{u_depth}];\n    {t} y[{no}][{y_depth}];\n}} {p}_state;\n",
            s.max_lag()
        );
        self.head(&format!("{} model", s.kind()), &details, opts, &state);
        let (c, r) = (&mut self.source, &self.r);
        activations_c(c, r, &[topo]);
        network_c(c, r, "network", topo, m.params());
        let _ = write!(c, "\n{}", r.scalings(m.input_scaling(), m.output_scaling()));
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
static void push_u({p}_state *s, const {t} *u) {{
    int c, k;
    for (c = 0; c < {ni}; c++) {{
        for (k = {u_depth} - 1; k > 0; k--) s->u[c][k] = s->u[c][k - 1];
        s->u[c][0] = (u[c] - U_CENTER[c]) * U_GAIN[c];
    }}
}}

/* out: scaled outputs of this sample, now the most recent past. */
static void push_y({p}_state *s, const {t} *scaled) {{
    int c, k;
    for (c = 0; c < {no}; c++) {{
        for (k = {y_depth} - 1; k > 0; k--) s->y[c][k] = s->y[c][k - 1];
        s->y[c][0] = scaled[c];
    }}
}}

/* The regressor of this sample (u already pushed). */
static void regressor(const {p}_state *s, {t} *x) {{
{reg}}}

/* The scaled output of this sample from the past (u already pushed). */
static void output({p}_state *s, {t} *out) {{
    {t} x[{nreg}];
    regressor(s, x);
    network(x, out);
}}

void {p}_reset({p}_state *s) {{
    {t} zero_u[{ni}], zero_y[{no}];
    int c, k;
    for (c = 0; c < {ni}; c++) zero_u[c] = 0.0{f};
    for (c = 0; c < {no}; c++) zero_y[c] = (0.0{f} - Y_CENTER[c]) * Y_GAIN[c];
    memset(s, 0, sizeof *s);
    for (k = 0; k < {u_depth}; k++) push_u(s, zero_u);
    for (k = 0; k < {y_depth}; k++) push_y(s, zero_y);
}}

void {p}_init({p}_state *s, const {t} *u_window, const {t} *y_window) {{
    {t} u[{ni}], y[{no}];
    int c, i;
    {p}_reset(s);
    for (i = 0; i < {up}_WINDOW; i++) {{
        for (c = 0; c < {ni}; c++) u[c] = u_window[c * {up}_WINDOW + i];
        for (c = 0; c < {no}; c++) y[c] = (y_window[c * {up}_WINDOW + i] - Y_CENTER[c]) * Y_GAIN[c];
        push_u(s, u);
        push_y(s, y);
    }}
}}

void {p}_step({p}_state *s, const {t} *u, {t} *y) {{
    {t} out[{no}];
    int c;
    push_u(s, u);
    output(s, out);
    for (c = 0; c < {no}; c++) y[c] = out[c] / Y_GAIN[c] + Y_CENTER[c];
    push_y(s, out);
}}

void {p}_predict({p}_state *s, const {t} *u, const {t} *y_measured, {t} *y) {{
    {t} out[{no}], meas[{no}];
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
}
