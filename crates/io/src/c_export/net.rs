//! The networks' C: the activations by `sysid_core::net::fastmath`'s algorithms and the
//! forward pass of `sysid_core::net::forward`.

use super::list;
use std::fmt::Write as _;
use sysid_core::net::{Activation, Topology};

/// The activations a network uses, its weights, and `static void network(x, out)`: the
/// forward pass of `sysid_core::net::forward`, sums in its order.
pub(super) fn network_c(c: &mut String, t: &Topology, params: &[f64]) {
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
