//! The five-state gimbal models: physics and hybrid.

use super::net::{activations_c, network_c};
use super::{COptions, Gen, Real};
use crate::error::IoError;
use std::fmt::Write as _;
use sysid_core::gimbal::linear::{rest_state, Discrete, N_STATES, OUTPUT};
use sysid_core::gimbal::{Hybrid, HybridSpec};

/// `PHI`, `GAMMA`, `REST` and `linear_row`: row `i` of `Phi x + Gamma [u, 1]`, summed as
/// `Discrete::step` sums it (in float with `Phi - I`, [`Real::transition`]).
fn linear_c(c: &mut String, r: &Real, d: &Discrete, rest: [f64; N_STATES]) {
    let (t, f) = (r.t(), r.f());
    let phi = r.transition(&d.phi, N_STATES);
    let _ = writeln!(
        c,
        "\n{}{}{}{}\nstatic {t} linear_row(const {t} *x, int i, {t} u) {{\n    {t} acc = -0.0{f};\n    int k;\n    for (k = 0; k < {N_STATES}; k++) acc += PHI[i][k] * x[k];\n    return acc + GAMMA[i][0] * u + GAMMA[i][1] * 1.0{f};\n}}",
        r.transition_note("PHI"),
        r.matrix("PHI", &phi, N_STATES),
        r.matrix("GAMMA", &d.gamma, 2),
        r.vector("REST", &rest),
    );
}

/// `z[i] = (feature i - center) * gain;` lines: the hybrid's scaled features of the state
/// `x` and the input `u` (C expressions).
pub(super) fn features_c(r: &Real, spec: &HybridSpec, x: &str, u: &str) -> String {
    spec.features
        .iter()
        .zip(&spec.feature_scaling)
        .enumerate()
        .map(|(i, (feature, sc))| {
            let value = feature
                .state()
                .map_or(u.to_string(), |k| format!("{x}[{k}]"));
            format!(
                "    z[{i}] = ({value} - {}) * {};\n",
                r.num(sc.center()),
                r.num(sc.gain())
            )
        })
        .collect()
}

impl Gen {
    pub(super) fn hybrid(&mut self, h: &Hybrid, opts: &COptions) -> Result<(), IoError> {
        let (p, r) = (self.p.clone(), &self.r);
        let t = r.t();
        let d = h.discretised(opts.sample_rate).ok_or_else(|| {
            IoError::Export("the hybrid's trained physical parameters are not physical".into())
        })?;
        let spec = h.spec();
        let features: Vec<&str> = spec.features.iter().map(|f| f.name()).collect();
        let details = vec![
            "the thesis's physics model with a network torque: x = [I, theta, omega, g, g'],".into(),
            format!(
                "x+ = Phi x + Gamma [u, 1] + gamma_T T, T = {} (net(z) - net(z_rest)) N m, z = scaled {}",
                r.num(spec.torque_scale),
                features.join(", ")
            ),
            format!("discretised at {} Hz; starts from rest", opts.sample_rate),
        ];
        // Without a network (a grey-box fit) the model is its physics alone.
        let torque = spec.topology.as_ref().map(|topo| {
            let mut c = String::new();
            activations_c(&mut c, r, &[topo]);
            network_c(&mut c, r, "network", topo, &d.weights);
            let z = features_c(r, spec, "s->x", "u[0]");
            let _ = writeln!(
                c,
                "{}\n/* The network torque of this sample (N m), from the state and the input. */\nstatic {t} torque(const {p}_state *s, const {t} *u) {{\n    {t} z[{}], out[1];\n    (void)s;\n    (void)u;\n{z}    network(z, out);\n    return {} * (out[0] - {});\n}}",
                r.vector("TORQUE", &d.torque),
                spec.features.len(),
                r.num(spec.torque_scale),
                r.num(d.anchor)
            );
            c
        });
        self.gimbal_model("hybrid model", &details, opts, &d.model, d.rest, torque);
        Ok(())
    }

    pub(super) fn physics(&mut self, params: &sysid_core::gimbal::GimbalParams, opts: &COptions) {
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
        let t = self.r.t();
        let state = format!(
            "#define {up}_N_INPUTS 1\n#define {up}_N_OUTPUTS 1\n/* A state model needs no measured window; init starts it at rest. */\n#define {up}_WINDOW 0\n\ntypedef struct {{\n    {t} x[{N_STATES}];\n}} {p}_state;\n"
        );
        self.head(what, details, opts, &state);
        let c = &mut self.source;
        linear_c(c, &self.r, d, rest);
        let (declare, update) = match &torque {
            Some(code) => {
                c.push_str(code);
                (
                    ", t = torque(s, u)",
                    "linear_row(s->x, i, u[0]) + TORQUE[i] * t".to_string(),
                )
            }
            None => ("", "linear_row(s->x, i, u[0])".to_string()),
        };
        let update = self.r.next_state("s->x[i]", &update);
        let _ = writeln!(
            c,
            r#"
void {p}_reset({p}_state *s) {{
    memcpy(s->x, REST, sizeof REST);
}}

void {p}_step({p}_state *s, const {t} *u, {t} *y) {{
    {t} next[{N_STATES}]{declare};
    int i;
    y[0] = s->x[{OUTPUT}];
    for (i = 0; i < {N_STATES}; i++) next[i] = {update};
    memcpy(s->x, next, sizeof next);
}}

void {p}_init({p}_state *s, const {t} *u_window, const {t} *y_window) {{
    (void)u_window;
    (void)y_window;
    {p}_reset(s);
}}

/* An output-error model: its prediction is its simulation. */
void {p}_predict({p}_state *s, const {t} *u, const {t} *y_measured, {t} *y) {{
    (void)y_measured;
    {p}_step(s, u, y);
}}"#
        );
    }
}
