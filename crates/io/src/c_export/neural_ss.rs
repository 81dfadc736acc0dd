//! The neural state-space model: `x+ = A x + B u + b + f(x, u)`, `y = C x + g(x)`, its
//! state estimated by a linear encoder of the past window, all in scaled units.

use super::net::{activations_c, network_c};
use super::{COptions, Gen};
use std::fmt::Write as _;
use sysid_core::net::Topology;
use sysid_core::ssm::NeuralSs;

impl Gen {
    pub(super) fn neural_ss(&mut self, m: &NeuralSs, opts: &COptions) {
        let (p, up) = (self.p.clone(), self.p.to_ascii_uppercase());
        let (t, f) = (self.r.t(), self.r.f());
        let spec = m.spec();
        let parts = m.parts();
        let (nx, lags) = (spec.n_states, spec.encoder_lags);
        let (nu, ny) = (spec.input_scaling.len(), spec.output_scaling.len());
        let net = |t: &Topology| {
            let sizes: Vec<String> = t.sizes().iter().map(|n| n.to_string()).collect();
            let acts: Vec<&str> = t.activations().iter().map(|a| a.name()).collect();
            format!("{} ({})", sizes.join("-"), acts.join(", "))
        };
        let details = vec![
            format!(
                "x+ = A x + B u + b + f(x, u), y = C x{}: {nx} states, f a network {}{}",
                if spec.output_topology.is_some() { " + g(x)" } else { "" },
                net(&spec.topology),
                spec.output_topology
                    .as_ref()
                    .map(|g| format!(", g a network {}", net(g)))
                    .unwrap_or_default()
            ),
            format!("the state from an encoder of the window: x = E [y(n-1..n-{lags}), u(n-1..n-{lags})] + e"),
            "step runs the model (its outputs enter the window); predict gives y from the state,"
                .into(),
            "then the encoder re-estimates the state from the measured window (as gimbal-sysid's one step)".into(),
            "inputs and outputs scaled to [-1, 1] by the training data's range".into(),
        ];
        let state = format!(
            "#define {up}_N_INPUTS {nu}\n#define {up}_N_OUTPUTS {ny}\n#define {up}_N_STATES {nx}\n#define {up}_WINDOW {lags}\n\n/* The state x and the encoder's window, scaled: u[c][k], y[c][k] are input and output c at lag k + 1. */\ntypedef struct {{\n    {t} x[{nx}];\n    {t} u[{nu}][{lags}];\n    {t} y[{ny}][{lags}];\n}} {p}_state;\n"
        );
        self.head("neural state-space model", &details, opts, &state);
        let (c, r) = (&mut self.source, &self.r);
        let nets: Vec<&Topology> = [Some(&spec.topology), spec.output_topology.as_ref()]
            .into_iter()
            .flatten()
            .collect();
        activations_c(c, r, &nets);
        network_c(c, r, "state_net", &spec.topology, parts.state_net);
        if let Some(g) = &spec.output_topology {
            network_c(c, r, "output_net", g, parts.output_net);
        }
        let _ = write!(
            c,
            "\n{}{}{}{}{}{}{}{}",
            r.transition_note("A"),
            r.matrix("A", &r.transition(parts.a, nx), nx),
            r.matrix("B", parts.b, nu),
            r.vector("BIAS", parts.bias),
            r.matrix("C", parts.c, nx),
            r.matrix("E", parts.e, lags * (ny + nu)),
            r.vector("E_BIAS", parts.e_bias),
            r.scalings(&spec.input_scaling, &spec.output_scaling),
        );
        // Without an output network, y = C x alone.
        let (g_declare, g_call, g_add, g_add_doc) = match spec.output_topology {
            Some(_) => (
                format!("\n    {t} g[{ny}];"),
                "\n    output_net(s->x, g);",
                " + g[k]",
                " + g(x)",
            ),
            None => (String::new(), "", "", ""),
        };
        let _ = writeln!(
            c,
            r#"
/* x = e + E [y(n-1..n-lags), u(n-1..n-lags)], from the window. */
static void encode({p}_state *s) {{
    {t} acc;
    int j, c, m;
    for (j = 0; j < {nx}; j++) {{
        acc = -0.0{f};
        for (c = 0; c < {ny}; c++)
            for (m = 0; m < {lags}; m++) acc += E[j][c * {lags} + m] * s->y[c][m];
        for (c = 0; c < {nu}; c++)
            for (m = 0; m < {lags}; m++) acc += E[j][({ny} + c) * {lags} + m] * s->u[c][m];
        s->x[j] = E_BIAS[j] + acc;
    }}
}}

/* y = C x{g_add_doc}, scaled. */
static void output(const {p}_state *s, {t} *y) {{
    {t} acc;{g_declare}
    int j, k;{g_call}
    for (k = 0; k < {ny}; k++) {{
        acc = -0.0{f};
        for (j = 0; j < {nx}; j++) acc += C[k][j] * s->x[j];
        y[k] = acc{g_add};
    }}
}}

/* x+ = A x + B u + b + f(x, u), u scaled. */
static void advance({p}_state *s, const {t} *u) {{
    {t} z[{nz}], dx[{nx}], next[{nx}], ax, bu;
    int j, k;
    for (j = 0; j < {nx}; j++) z[j] = s->x[j];
    for (k = 0; k < {nu}; k++) z[{nx} + k] = u[k];
    state_net(z, dx);
    for (j = 0; j < {nx}; j++) {{
        ax = -0.0{f};
        for (k = 0; k < {nx}; k++) ax += A[j][k] * s->x[k];
        bu = -0.0{f};
        for (k = 0; k < {nu}; k++) bu += B[j][k] * u[k];
        next[j] = {next};
    }}
    memcpy(s->x, next, sizeof next);
}}

/* The scaled u and y of this sample enter the window. */
static void push({p}_state *s, const {t} *u, const {t} *y) {{
    int c, k;
    for (c = 0; c < {nu}; c++) {{
        for (k = {lags} - 1; k > 0; k--) s->u[c][k] = s->u[c][k - 1];
        s->u[c][0] = u[c];
    }}
    for (c = 0; c < {ny}; c++) {{
        for (k = {lags} - 1; k > 0; k--) s->y[c][k] = s->y[c][k - 1];
        s->y[c][0] = y[c];
    }}
}}

void {p}_reset({p}_state *s) {{
    {t} u[{nu}], y[{ny}];
    int c, i;
    for (c = 0; c < {nu}; c++) u[c] = (0.0{f} - U_CENTER[c]) * U_GAIN[c];
    for (c = 0; c < {ny}; c++) y[c] = (0.0{f} - Y_CENTER[c]) * Y_GAIN[c];
    for (i = 0; i < {lags}; i++) push(s, u, y);
    encode(s);
}}

void {p}_init({p}_state *s, const {t} *u_window, const {t} *y_window) {{
    {t} u[{nu}], y[{ny}];
    int c, i;
    for (i = 0; i < {up}_WINDOW; i++) {{
        for (c = 0; c < {nu}; c++) u[c] = (u_window[c * {up}_WINDOW + i] - U_CENTER[c]) * U_GAIN[c];
        for (c = 0; c < {ny}; c++) y[c] = (y_window[c * {up}_WINDOW + i] - Y_CENTER[c]) * Y_GAIN[c];
        push(s, u, y);
    }}
    encode(s);
}}

void {p}_step({p}_state *s, const {t} *u, {t} *y) {{
    {t} us[{nu}], ys[{ny}];
    int c;
    for (c = 0; c < {nu}; c++) us[c] = (u[c] - U_CENTER[c]) * U_GAIN[c];
    output(s, ys);
    for (c = 0; c < {ny}; c++) y[c] = ys[c] / Y_GAIN[c] + Y_CENTER[c];
    advance(s, us);
    push(s, us, ys);
}}

void {p}_predict({p}_state *s, const {t} *u, const {t} *y_measured, {t} *y) {{
    {t} us[{nu}], ys[{ny}];
    int c;
    output(s, ys);
    for (c = 0; c < {ny}; c++) {{
        y[c] = ys[c] / Y_GAIN[c] + Y_CENTER[c];
        ys[c] = (y_measured[c] - Y_CENTER[c]) * Y_GAIN[c];
    }}
    for (c = 0; c < {nu}; c++) us[c] = (u[c] - U_CENTER[c]) * U_GAIN[c];
    push(s, us, ys);
    encode(s);
}}"#,
            nz = nx + nu,
            next = r.next_state("s->x[j]", "ax + bu + BIAS[j] + dx[j]"),
        );
    }
}
