//! The adaptation updates as C, beside the model they adapt: `NAME_rls_update` (recursive
//! least squares on a network's output layer) computes what `sysid_core::adapt::Rls`
//! computes, operation for operation, so its f64 outputs and weights are bit-identical.

use super::net::network_c;
use super::Gen;
use crate::error::IoError;
use std::fmt::Write as _;
use sysid_core::net::{Activation, Topology};
use sysid_core::NeuralModel;

/// `sysid_core::adapt::Rls`'s prior variance of an output weight.
const RLS_PRIOR: f64 = 1.0;

impl Gen {
    /// RLS with forgetting `forgetting` on `m`'s output layer, after [`Gen::neural`].
    pub(super) fn rls(&mut self, m: &NeuralModel, forgetting: f64) -> Result<(), IoError> {
        let topo = m.topology();
        if topo.activations().last() != Some(&Activation::Linear) {
            return Err(IoError::Export(
                "rls needs a linear output layer, which this network has not".into(),
            ));
        }
        let (p, up) = (self.p.clone(), self.p.to_ascii_uppercase());
        let sizes = topo.sizes();
        let layers = topo.n_layers();
        let n_in = sizes[layers - 1];
        let ny = topo.n_outputs();
        let dim = n_in + 1;
        let at = topo.n_params() - dim * ny;
        let params = m.params();
        let (c, r) = (&mut self.source, &self.r);
        let _ = writeln!(c, "\n/* ---- RLS on the output layer ---- */");
        let phi = if layers > 1 {
            let hidden = Topology::new(
                sizes[0],
                &sizes[1..layers - 1],
                n_in,
                &topo.activations()[..layers - 1],
            )
            .map_err(|e| IoError::Export(e.to_string()))?;
            network_c(c, r, "hidden", &hidden, &params[..at]);
            "    hidden(x, phi);\n".to_string()
        } else {
            format!("    for (i = 0; i < {n_in}; i++) phi[i] = x[i];\n")
        };
        c.push_str(&r.matrix("RLS_W_START", &params[at..at + n_in * ny], n_in));
        c.push_str(&r.vector("RLS_B_START", &params[at + n_in * ny..]));
        let _ = write!(
            c,
            r#"
void {p}_rls_reset({p}_rls_state *s) {{
    int i, j;
    {p}_reset(&s->model);
    for (i = 0; i < {ny}; i++) {{
        for (j = 0; j < {n_in}; j++) s->w[i][j] = RLS_W_START[i][j];
        s->b[i] = RLS_B_START[i];
    }}
    for (i = 0; i < {dim}; i++)
        for (j = 0; j < {dim}; j++) s->P[i][j] = i == j ? {prior} : 0.0;
    s->seen = 0;
    s->guard_events = 0;
}}

void {p}_rls_update({p}_rls_state *s, const double *u, const double *y_measured, double *y_hat) {{
    double x[{nreg}], phi[{dim}], out[{ny}], meas[{ny}], pphi[{dim}], gain[{dim}];
    double w[{ny}][{n_in}], b[{ny}], acc, denom, trace, fade, m, e;
    int i, j, k, bad = 0;
    push_u(&s->model, u);
    for (k = 0; k < {ny}; k++) meas[k] = (y_measured[k] - Y_CENTER[k]) * Y_GAIN[k];
    if (s->seen < {up}_WINDOW) {{
        s->seen++;
        for (k = 0; k < {ny}; k++) y_hat[k] = y_measured[k];
        push_y(&s->model, meas);
        return;
    }}
    regressor(&s->model, x);
{phi}    phi[{n_in}] = 1.0;
    for (k = 0; k < {ny}; k++) {{
        acc = -0.0;
        for (i = 0; i < {n_in}; i++) acc += s->w[k][i] * phi[i];
        out[k] = s->b[k] + acc;
        y_hat[k] = out[k] / Y_GAIN[k] + Y_CENTER[k];
    }}
    push_y(&s->model, meas);
    for (i = 0; i < {dim}; i++) {{
        acc = -0.0;
        for (j = 0; j < {dim}; j++) acc += s->P[i][j] * phi[j];
        pphi[i] = acc;
    }}
    acc = -0.0;
    for (i = 0; i < {dim}; i++) acc += phi[i] * pphi[i];
    denom = {forgetting} + acc;
    for (i = 0; i < {dim}; i++) gain[i] = pphi[i] / denom;
    trace = -0.0;
    for (i = 0; i < {dim}; i++) trace += s->P[i][i];
    /* Forgets only while the covariance is below its start: no wind-up. */
    fade = trace < {start_trace} ? {forgetting} : 1.0;
    for (i = 0; i < {dim}; i++)
        for (j = 0; j < {dim}; j++) s->P[i][j] = (s->P[i][j] - gain[i] * pphi[j]) / fade;
    for (i = 0; i < {dim}; i++)
        for (j = 0; j < i; j++) {{
            m = 0.5 * (s->P[i][j] + s->P[j][i]);
            s->P[i][j] = m;
            s->P[j][i] = m;
        }}
    memcpy(w, s->w, sizeof w);
    memcpy(b, s->b, sizeof b);
    for (k = 0; k < {ny}; k++) {{
        e = meas[k] - out[k];
        for (i = 0; i < {n_in}; i++) s->w[k][i] += gain[i] * e;
        s->b[k] += gain[{n_in}] * e;
    }}
    for (k = 0; k < {ny}; k++) {{
        for (i = 0; i < {n_in}; i++) bad |= !isfinite(s->w[k][i]);
        bad |= !isfinite(s->b[k]);
    }}
    for (i = 0; i < {dim}; i++)
        for (j = 0; j < {dim}; j++) bad |= !isfinite(s->P[i][j]);
    if (bad) {{
        /* Refused: the weights before, the covariance at its prior. */
        memcpy(s->w, w, sizeof w);
        memcpy(s->b, b, sizeof b);
        for (i = 0; i < {dim}; i++)
            for (j = 0; j < {dim}; j++) s->P[i][j] = i == j ? {prior} : 0.0;
        s->guard_events++;
    }}
}}

void {p}_rls_values(const {p}_rls_state *s, double *values) {{
    int i, k, at = 0;
    for (k = 0; k < {ny}; k++) {{
        for (i = 0; i < {n_in}; i++) values[at++] = s->w[k][i];
        values[at++] = s->b[k];
    }}
}}
"#,
            nreg = m.structure().n_regressors().max(1),
            prior = r.num(RLS_PRIOR),
            start_trace = r.num(RLS_PRIOR * dim as f64),
            forgetting = r.num(forgetting),
        );
        let _ = write!(
            self.api,
            r#"
/* Online adaptation by recursive least squares on the output layer (forgetting {forgetting}),
 * as `gimbal-sysid adapt --method rls`: the regressors read the measured outputs.
 *
 * {p}_rls_reset(s)                   the trained weights, the delay lines at rest
 * {p}_rls_update(s, u, ym, y)        y: this sample's prediction from the past (the measured
 *                                    outputs during the first {up}_WINDOW samples); then
 *                                    learns from ym, the measured outputs
 * {p}_rls_values(s, v)               the output layer now: per output its weights, then its
 *                                    bias ({up}_RLS_N_VALUES values)
 */
#define {up}_RLS_N_VALUES {n_values}
typedef struct {{
    {p}_state model;
    double w[{ny}][{n_in}];
    double b[{ny}];
    double P[{dim}][{dim}];
    long seen;
    long guard_events;
}} {p}_rls_state;

void {p}_rls_reset({p}_rls_state *s);
void {p}_rls_update({p}_rls_state *s, const double *u, const double *y_measured, double *y);
void {p}_rls_values(const {p}_rls_state *s, double *values);
"#,
            n_values = dim * ny
        );
        Ok(())
    }
}
