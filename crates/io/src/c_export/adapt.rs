//! The adaptation updates as C, beside the model they adapt: `NAME_rls_update` (recursive
//! least squares on a network's output layer) and `NAME_ekf_update` (the extended Kalman
//! filter on a physics or hybrid model) compute what `sysid_core::adapt::Rls` and `Ekf`
//! compute, operation for operation, so their f64 outputs and parameters are bit-identical.

use super::gimbal::features_c;
use super::net::{network_c, network_grad_c};
use super::Gen;
use crate::error::IoError;
use std::fmt::Write as _;
use sysid_core::adapt::{Ekf, QUIET};
use sysid_core::gimbal::linear::{N_STATES, OUTPUT};
use sysid_core::gimbal::FitParam;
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

/// The C field of a physical parameter in `ekf_gimbal`.
fn field(f: FitParam) -> &'static str {
    match f {
        FitParam::Inertia => "inertia",
        FitParam::Spring => "spring",
        FitParam::Damping => "damping",
        FitParam::TorqueConstant => "torque_constant",
        FitParam::Bias => "bias_torque",
        FitParam::GyroWn => "gyro_wn",
        FitParam::GyroQ => "gyro_q",
    }
}

/// The body of `FitParam::derivative`'s `(dA, dB)` for `f`, entry for entry.
fn derivative_c(f: FitParam) -> &'static str {
    match f {
        FitParam::Inertia => "    da[10] = -p->torque_constant / (j * j);\n    da[11] = p->spring / (j * j);\n    da[12] = p->damping / (j * j);\n    db[5] = -p->bias_torque / (j * j);\n",
        FitParam::Spring => "    da[11] = -1.0 / j;\n",
        FitParam::Damping => "    da[12] = -1.0 / j;\n",
        FitParam::TorqueConstant => "    da[10] = 1.0 / j;\n",
        FitParam::Bias => "    db[5] = 1.0 / j;\n",
        FitParam::GyroWn => "    da[22] = 2.0 * wn;\n    da[23] = -2.0 * wn;\n    da[24] = -1.0 / p->gyro_q;\n",
        FitParam::GyroQ => "    da[24] = wn / (p->gyro_q * p->gyro_q);\n",
    }
}

impl Gen {
    /// The EKF of `sysid_core::adapt::Ekf` on a physics or hybrid model, after the model's
    /// own code: the discretisation and its derivatives (`Discrete::with_derivatives`, by the
    /// same plain-loop matrix exponential), the model's step with its Jacobians, and the
    /// filter, operation for operation.
    pub(super) fn ekf(&mut self, ekf: &Ekf) -> Result<(), IoError> {
        let d = ekf.design();
        let spec = d.model.spec();
        let (p, up) = (self.p.clone(), self.p.to_ascii_uppercase());
        let nc = spec.free.len();
        let nz = N_STATES + nc;
        let r = &self.r;
        let base = d.model.physics();
        let mut c = String::new();
        let _ = writeln!(
            c,
            "\n/* ---- EKF on the state and the physical parameters ---- */\n#define NC {nc}\n#define NZ {nz}"
        );
        let fields = [
            ("amp_gain", base.amp_gain),
            ("current_scale", base.current_scale),
            ("inductance", base.inductance),
            ("resistance", base.resistance),
            ("back_emf", base.back_emf),
            ("torque_constant", base.torque_constant),
            ("inertia", base.inertia),
            ("spring", base.spring),
            ("bias_torque", base.bias_torque),
            ("damping", base.damping),
            ("gyro_wn", base.gyro_wn),
            ("gyro_q", base.gyro_q),
        ];
        let _ = writeln!(
            c,
            "typedef struct {{\n{}}} ekf_gimbal;\n\n/* The physics the adaptation starts from. */\nstatic const ekf_gimbal EKF_BASE = {{{}}};",
            fields
                .iter()
                .map(|(n, _)| format!("    double {n};\n"))
                .collect::<String>(),
            r.list(fields.iter().map(|f| f.1))
        );
        c.push_str(&r.matrix("EKF_Q", d.q, N_STATES));
        c.push_str(&r.matrix("EKF_P0", d.p0, nz));
        c.push_str(&r.vector("EKF_TOLERANCE", d.tolerance));
        c.push_str(&r.vector("EKF_BOUND", d.bound));
        c.push_str(&r.vector("EKF_CAP", d.cap));
        let _ = writeln!(
            c,
            "static const double EKF_FS = {};\nstatic const double EKF_R = {};\nstatic const double EKF_FORGETTING = {};\nstatic const double EKF_QUIET = {};",
            r.num(d.fs),
            r.num(d.r),
            r.num(d.forgetting),
            r.num(QUIET)
        );
        // The free parameters: physics_at, the chain rule's factor, the derivatives.
        let mut physics_at = String::new();
        let mut chain = String::new();
        let mut derivatives = String::new();
        for (i, &f) in spec.free.iter().enumerate() {
            let name = field(f);
            if f == FitParam::Bias {
                let _ = writeln!(physics_at, "    p->{name} += theta[{i}];");
                let _ = writeln!(chain, "    chain[{i}] = 1.0;");
            } else {
                let _ = writeln!(physics_at, "    p->{name} *= exp(theta[{i}]);");
                let _ = writeln!(chain, "    chain[{i}] = p->{name};");
            }
            let _ = write!(
                derivatives,
                "\nstatic void derivative_{i}(const ekf_gimbal *p, double *da, double *db) {{\n    double j = p->inertia, wn = p->gyro_wn;\n    int k;\n    (void)j;\n    (void)wn;\n    for (k = 0; k < 25; k++) da[k] = 0.0;\n    for (k = 0; k < 10; k++) db[k] = 0.0;\n{}}}\n",
                derivative_c(f)
            );
        }
        let derivative_calls: String = (0..nc)
            .map(|i| format!("        if (i == {i}) derivative_{i}(p, da, db);\n"))
            .collect();
        let _ = write!(
            c,
            r#"{derivatives}
/* linear::continuous: A (5 x 5) and B (5 x 2), row-major. */
static void continuous(const ekf_gimbal *p, double *a, double *b) {{
    double l = p->inductance, j = p->inertia, wn2 = p->gyro_wn * p->gyro_wn;
    int k;
    for (k = 0; k < 25; k++) a[k] = 0.0;
    for (k = 0; k < 10; k++) b[k] = 0.0;
    a[0] = -(p->resistance + p->amp_gain * p->current_scale) / l;
    a[2] = -p->back_emf / l;
    a[7] = 1.0;
    a[10] = p->torque_constant / j;
    a[11] = -p->spring / j;
    a[12] = -p->damping / j;
    a[19] = 1.0;
    a[22] = wn2;
    a[23] = -wn2;
    a[24] = -p->gyro_wn / p->gyro_q;
    b[0] = p->amp_gain / l;
    b[5] = p->bias_torque / j;
}}

/* [[A, B], [0, 0]] ts, 7 x 7. */
static void augmented(const double *a, const double *b, double ts, double *m) {{
    int i, k;
    for (i = 0; i < 7; i++)
        for (k = 0; k < 7; k++)
            m[i * 7 + k] = i < 5 ? (k < 5 ? a[i * 5 + k] * ts : b[i * 2 + (k - 5)] * ts) : 0.0;
}}

/* c = a b, n x n row-major. */
static void product(const double *a, const double *b, int n, double *c) {{
    int i, j, k;
    double acc;
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {{
            acc = -0.0;
            for (k = 0; k < n; k++) acc += a[i * n + k] * b[k * n + j];
            c[i * n + j] = acc;
        }}
}}

/* expm::expm_rows: scaling and squaring with 20 Taylor terms, 7 x 7. */
static void expm(const double *m, double *e) {{
    double scaled[49], term[49], next[49], norm = 0.0, acc, scale, inv;
    int i, k, squarings = 0;
    for (k = 0; k < 7; k++) {{
        acc = -0.0;
        for (i = 0; i < 7; i++) acc += fabs(m[i * 7 + k]);
        norm = fmax(norm, acc);
    }}
    if (norm > 0.5) squarings = (int)ceil(log2(norm / 0.5));
    scale = ldexp(1.0, -squarings);
    for (i = 0; i < 49; i++) {{
        scaled[i] = m[i] * scale;
        term[i] = i % 8 == 0 ? 1.0 : 0.0;
        e[i] = term[i];
    }}
    for (k = 1; k <= 20; k++) {{
        inv = 1.0 / (double)k;
        product(term, scaled, 7, next);
        for (i = 0; i < 49; i++) {{
            term[i] = next[i] * inv;
            e[i] += term[i];
        }}
    }}
    for (k = 0; k < squarings; k++) {{
        product(e, e, 7, next);
        memcpy(e, next, sizeof next);
    }}
}}

/* e = a b + c d (7 x 7): each entry one sum over the terms of a b, then of c d. */
static void product_sum(const double *a, const double *b, const double *c, const double *d, double *e) {{
    int i, j, k;
    double acc;
    for (i = 0; i < 7; i++)
        for (j = 0; j < 7; j++) {{
            acc = -0.0;
            for (k = 0; k < 7; k++) acc += a[i * 7 + k] * b[k * 7 + j];
            for (k = 0; k < 7; k++) acc += c[i * 7 + k] * d[k * 7 + j];
            e[i * 7 + j] = acc;
        }}
}}

/* expm::expm_derivatives: the derivatives of exp(m) along each dms[i]. */
static void expm_derivatives(const double *m, double dms[NC][49], double de[NC][49]) {{
    double ms[49], dss[NC][49], term[49], dterm[NC][49], sum[49], next[49];
    double norm = 0.0, widest, col, scale, inv;
    int i, k, d, squarings = 0;
    for (k = 0; k < 7; k++) {{
        widest = 0.0;
        for (d = 0; d < NC; d++) {{
            col = -0.0;
            for (i = 0; i < 7; i++) col += fabs(dms[d][i * 7 + k]);
            widest = fmax(widest, col);
        }}
        col = -0.0;
        for (i = 0; i < 7; i++) col += fabs(m[i * 7 + k]);
        norm = fmax(norm, col + widest);
    }}
    if (norm > 0.5) squarings = (int)ceil(log2(norm / 0.5));
    scale = ldexp(1.0, -squarings);
    for (i = 0; i < 49; i++) {{
        ms[i] = m[i] * scale;
        for (d = 0; d < NC; d++) {{
            dss[d][i] = dms[d][i] * scale;
            dterm[d][i] = 0.0;
            de[d][i] = 0.0;
        }}
        term[i] = i % 8 == 0 ? 1.0 : 0.0;
        sum[i] = term[i];
    }}
    for (k = 1; k <= 20; k++) {{
        inv = 1.0 / (double)k;
        for (d = 0; d < NC; d++) {{
            product_sum(term, dss[d], dterm[d], ms, next);
            for (i = 0; i < 49; i++) {{
                dterm[d][i] = next[i] * inv;
                de[d][i] += dterm[d][i];
            }}
        }}
        product(term, ms, 7, next);
        for (i = 0; i < 49; i++) {{
            term[i] = next[i] * inv;
            sum[i] += term[i];
        }}
    }}
    for (k = 0; k < squarings; k++) {{
        for (d = 0; d < NC; d++) {{
            product_sum(sum, de[d], de[d], sum, next);
            memcpy(de[d], next, sizeof next);
        }}
        product(sum, sum, 7, next);
        memcpy(sum, next, sizeof next);
    }}
}}

/* Phi and Gamma from the top rows of a 7 x 7 exponential. */
static void from_exp(const double *e, double *phi, double *gamma) {{
    int i, k;
    for (i = 0; i < 5; i++) {{
        for (k = 0; k < 5; k++) phi[i * 5 + k] = e[i * 7 + k];
        gamma[i * 2] = e[i * 7 + 5];
        gamma[i * 2 + 1] = e[i * 7 + 6];
    }}
}}

/* Discrete::with_derivatives: Phi, Gamma and their derivatives in each free parameter. */
static void discretise(const ekf_gimbal *p, double *phi, double *gamma, double dphi[][25], double dgamma[][10]) {{
    double a[25], b[10], da[25], db[10], m[49], dms[NC][49], de[NC][49], e[49], ts = 1.0 / EKF_FS;
    int i;
    continuous(p, a, b);
    augmented(a, b, ts, m);
    for (i = 0; i < NC; i++) {{
{derivative_calls}        augmented(da, db, ts, dms[i]);
    }}
    expm_derivatives(m, dms, de);
    for (i = 0; i < NC; i++) from_exp(de[i], dphi[i], dgamma[i]);
    continuous(p, a, b);
    augmented(a, b, ts, m);
    expm(m, e);
    from_exp(e, phi, gamma);
}}
"#
        );
        let torque_c = match &spec.topology {
            Some(topo) => {
                network_grad_c(&mut c, r, "network", topo);
                let d0 = d.model.discretised(d.fs).ok_or_else(|| {
                    IoError::Export("the model's physical parameters are not physical".into())
                })?;
                let scaling = &spec.feature_scaling;
                let fx: String = spec
                    .features
                    .iter()
                    .enumerate()
                    .filter_map(|(f, feature)| feature.state().map(|state| (f, state)))
                    .map(|(f, state)| {
                        format!(
                            "    dt_dx = {scale} * dz[{f}] / {unit};\n    for (k = 0; k < 5; k++) fx[k][{state}] += s->torque[k] * dt_dx;\n",
                            scale = r.num(spec.torque_scale),
                            unit = r.num(scaling[f].unit()),
                        )
                    })
                    .collect();
                format!(
                    "    double z[{nf}], out[1], dz[{nf}], dt_dx;\n    (void)dt_dx;\n{z}    network_grad(z, out, dz);\n    torque = {scale} * (out[0] - {anchor});\n    for (k = 0; k < 5; k++) next[k] = linear[k] + s->torque[k] * torque;\n    memcpy(fx, s->phi, sizeof s->phi);\n{fx}",
                    nf = spec.features.len(),
                    z = features_c(r, spec, "x", "u"),
                    scale = r.num(spec.torque_scale),
                    anchor = r.num(d0.anchor),
                )
            }
            None => "    for (k = 0; k < 5; k++) next[k] = linear[k];\n    memcpy(fx, s->phi, sizeof s->phi);\n".into(),
        };
        // The hybrid's torque's column and its derivatives, at the unit bias.
        let unit = if spec.topology.is_some() {
            "    unit = *p;\n    unit.bias_torque = 1.0;\n    discretise(&unit, uphi, ugamma, duphi, dugamma);\n    for (k = 0; k < 5; k++) {\n        s->torque[k] = ugamma[k * 2 + 1];\n        for (i = 0; i < NC; i++) s->dtorque[i][k] = dugamma[i][k * 2 + 1] * chain[i];\n    }\n"
        } else {
            "    (void)unit;\n    (void)uphi;\n    (void)ugamma;\n    (void)duphi;\n    (void)dugamma;\n"
        };
        let torque_term = if spec.topology.is_some() {
            "s->dtorque[i][k] * torque"
        } else {
            "0.0"
        };
        let _ = write!(
            c,
            r#"
/* The model at parameters theta (HybridSetup): false where they are unphysical. */
static int setup({p}_ekf_state *s, const double *theta) {{
    ekf_gimbal params = EKF_BASE, unit, *p = &params;
    double chain[NC], uphi[25], ugamma[10], duphi[NC][25], dugamma[NC][10];
    int i, k;
    for (i = 0; i < NC; i++)
        if (theta[i] != theta[i]) return 0;
{physics_at}{chain}    discretise(p, s->phi, s->gamma, s->dphi, s->dgamma);
    for (i = 0; i < NC; i++) {{
        for (k = 0; k < 25; k++) s->dphi[i][k] *= chain[i];
        for (k = 0; k < 10; k++) s->dgamma[i][k] *= chain[i];
    }}
    for (k = 0; k < 5; k++) s->rest[k] = 0.0;
    s->rest[1] = p->bias_torque / p->spring;
{unit}    for (i = 0; i < NC; i++) s->setup_at[i] = theta[i];
    return 1;
}}

/* next = F(x, u); fx = F_x, fth = F_theta (the free parameters' columns). */
static void step(const {p}_ekf_state *s, const double *x, double u, double *next, double fx[5][5], double fth[5][NC]) {{
    double linear[5], acc, torque = 0.0;
    int i, j, k;
    for (k = 0; k < 5; k++) {{
        acc = -0.0;
        for (j = 0; j < 5; j++) acc += s->phi[k * 5 + j] * x[j];
        linear[k] = acc + s->gamma[k * 2] * u + s->gamma[k * 2 + 1] * 1.0;
    }}
{torque_c}    (void)torque;
    for (k = 0; k < 5; k++)
        for (i = 0; i < NC; i++) {{
            acc = -0.0;
            for (j = 0; j < 5; j++) acc += s->dphi[i][k * 5 + j] * x[j];
            fth[k][i] = acc + s->dgamma[i][k * 2] * u + s->dgamma[i][k * 2 + 1] + {torque_term};
        }}
}}

static void symmetrise(double p[NZ][NZ]) {{
    int i, j;
    double m;
    for (i = 0; i < NZ; i++)
        for (j = 0; j < i; j++) {{
            m = 0.5 * (p[i][j] + p[j][i]);
            p[i][j] = m;
            p[j][i] = m;
        }}
}}

void {p}_ekf_reset({p}_ekf_state *s) {{
    memset(s, 0, sizeof *s);
    setup(s, s->theta);
    memcpy(s->x, s->rest, sizeof s->rest);
    memcpy(s->P, EKF_P0, sizeof EKF_P0);
}}

static void correct({p}_ekf_state *s, double y) {{
    double S = s->P[{o}][{o}] + EKF_R, k[NZ], row[NZ], innovation, before[NC], v;
    int i, j, moved = 0;
    for (i = 0; i < NZ; i++) {{
        k[i] = s->P[i][{o}] / S;
        row[i] = s->P[{o}][i];
    }}
    innovation = y - s->x[{o}];
    s->informative = 0;
    for (i = 5; i < NZ; i++)
        if (row[i] * row[i] / (S * s->P[i][i]) > EKF_QUIET * (1.0 - EKF_FORGETTING)) s->informative = 1;
    for (i = 0; i < NZ; i++)
        for (j = 0; j < NZ; j++) s->P[i][j] += -k[i] * row[j] - row[i] * k[j] + S * k[i] * k[j];
    symmetrise(s->P);
    for (i = 0; i < 5; i++) s->x[i] += k[i] * innovation;
    for (i = 0; i < NC; i++) {{
        before[i] = s->theta[i];
        v = s->theta[i] + k[5 + i] * innovation;
        s->theta[i] = v < -EKF_BOUND[i] ? -EKF_BOUND[i] : (v > EKF_BOUND[i] ? EKF_BOUND[i] : v);
        if (fabs(s->theta[i] - s->setup_at[i]) > EKF_TOLERANCE[i]) moved = 1;
    }}
    if (moved && !setup(s, s->theta)) {{
        memcpy(s->theta, before, sizeof before);
        s->guard_events++;
    }}
}}

static void propagate({p}_ekf_state *s, double u) {{
    double next[5], fx[5][5], fth[5][NC], a[NZ][NZ], ap[NZ][NZ], acc, v, sc;
    int i, j, k, bad = 0;
    step(s, s->x, u, next, fx, fth);
    for (i = 0; i < 5; i++) bad |= next[i] != next[i] || fabs(next[i]) >= 1e6;
    if (bad) {{
        memcpy(s->x, s->rest, sizeof s->rest);
        memcpy(s->P, EKF_P0, sizeof EKF_P0);
        s->guard_events++;
        return;
    }}
    memcpy(s->x, next, sizeof next);
    memset(a, 0, sizeof a);
    for (i = 0; i < 5; i++) {{
        for (j = 0; j < 5; j++) a[i][j] = fx[i][j];
        for (j = 0; j < NC; j++) a[i][5 + j] = fth[i][j];
    }}
    for (i = 5; i < NZ; i++) a[i][i] = 1.0;
    for (i = 0; i < NZ; i++)
        for (j = 0; j < NZ; j++) {{
            acc = -0.0;
            for (k = 0; k < NZ; k++) acc += a[i][k] * s->P[k][j];
            ap[i][j] = acc;
        }}
    for (i = 0; i < NZ; i++)
        for (j = 0; j < NZ; j++) {{
            acc = -0.0;
            for (k = 0; k < NZ; k++) acc += ap[i][k] * a[j][k];
            s->P[i][j] = acc;
        }}
    for (i = 0; i < 5; i++)
        for (j = 0; j < 5; j++) s->P[i][j] += EKF_Q[i][j];
    if (s->informative)
        for (i = 5; i < NZ; i++)
            for (j = 5; j < NZ; j++) s->P[i][j] /= EKF_FORGETTING;
    for (i = 0; i < NC; i++) {{
        v = s->P[5 + i][5 + i];
        if (v > EKF_CAP[i]) {{
            sc = sqrt(EKF_CAP[i] / v);
            for (j = 0; j < NZ; j++) {{
                s->P[5 + i][j] *= sc;
                s->P[j][5 + i] *= sc;
            }}
        }}
    }}
    symmetrise(s->P);
}}

void {p}_ekf_update({p}_ekf_state *s, const double *u, const double *y_measured, double *y) {{
    y[0] = s->x[{o}];
    correct(s, y_measured[0]);
    propagate(s, u[0]);
}}

void {p}_ekf_values(const {p}_ekf_state *s, double *values) {{
{values}}}
"#,
            o = OUTPUT,
            values = spec
                .free
                .iter()
                .enumerate()
                .map(|(i, &f)| {
                    let name = field(f);
                    if f == FitParam::Bias {
                        format!("    values[{i}] = EKF_BASE.{name} + s->theta[{i}];\n")
                    } else {
                        format!("    values[{i}] = EKF_BASE.{name} * exp(s->theta[{i}]);\n")
                    }
                })
                .collect::<String>()
        );
        self.source.push_str(&c);
        let names: Vec<&str> = spec.free.iter().map(|f| f.name()).collect();
        let _ = write!(
            self.api,
            r#"
/* Online adaptation by an extended Kalman filter on the five states and the physical
 * parameters {names} (forgetting {forgetting}, measurement noise sd {noise}), as
 * `gimbal-sysid adapt --method ekf`. The model is discretised again on the device when a
 * parameter has moved (a matrix exponential; the worst update's cost).
 *
 * {p}_ekf_reset(s)                   the trained parameters, the state at rest
 * {p}_ekf_update(s, u, ym, y)        y: this sample's prediction from the past; then the
 *                                    measured output ym corrects the state and parameters
 * {p}_ekf_values(s, v)               the parameters now, in SI ({up}_EKF_N_VALUES values:
 *                                    {names})
 */
#define {up}_EKF_N_VALUES {nc}
typedef struct {{
    double x[5];
    double theta[{nc}];
    double P[{nz}][{nz}];
    double phi[25], gamma[10], dphi[{nc}][25], dgamma[{nc}][10];
    double torque[5], dtorque[{nc}][5], rest[5], setup_at[{nc}];
    int informative;
    long guard_events;
}} {p}_ekf_state;

void {p}_ekf_reset({p}_ekf_state *s);
void {p}_ekf_update({p}_ekf_state *s, const double *u, const double *y_measured, double *y);
void {p}_ekf_values(const {p}_ekf_state *s, double *values);
"#,
            names = names.join(", "),
            forgetting = r.num(d.forgetting),
            noise = r.num(d.r.sqrt()),
        );
        Ok(())
    }
}
