//! The networks' C: the activations by `sysid_core::net::fastmath`'s algorithms and the
//! forward pass of `sysid_core::net::forward`.

use super::{Precision, Real};
use std::fmt::Write as _;
use sysid_core::net::{Activation, Topology};

/// The activation functions that `nets` use, once: an unused static function is a warning.
pub(super) fn activations_c(c: &mut String, r: &Real, nets: &[&Topology]) {
    let uses = |a: Activation| nets.iter().any(|t| t.activations().contains(&a));
    if uses(Activation::Tanh) || uses(Activation::Logsig) {
        c.push_str(&exp_c(r));
    }
    let (t, f) = (r.t(), r.f());
    if uses(Activation::Tanh) {
        let _ = write!(
            c,
            r#"
/* tanh(x): Cephes' rational form below |x| = 0.625, (1 - e^-2|x|) / (1 + e^-2|x|) beyond. */
static {t} gs_tanh({t} x) {{
    const {t} P0 = -9.64399179425052238628e-1{f}, P1 = -9.92877231001918586564e1{f},
                 P2 = -1.61468768441708447952e3{f};
    const {t} Q0 = 1.12811678491632931402e2{f}, Q1 = 2.23548839060100448583e3{f},
                 Q2 = 4.84406305325125486048e3{f};
    {t} ax = fabs{f}(x), z = x * x;
    {t} p = ((P0 * z + P1) * z + P2) * z * x;
    {t} q = ((z + Q0) * z + Q1) * z + Q2;
    {t} t = gs_exp_nonpositive(-2.0{f} * ax);
    int small = ax < 0.625{f} || x != x;
    {t} r = small ? p / q : (1.0{f} - t) / (1.0{f} + t);
    return small ? x + r : copysign{f}(r, x);
}}
"#
        );
    }
    if uses(Activation::Logsig) {
        let _ = write!(
            c,
            r#"
/* 1 / (1 + e^-x), through e^-|x|. */
static {t} gs_logistic({t} x) {{
    {t} t = gs_exp_nonpositive(-fabs{f}(x));
    {t} num = x >= 0.0{f} ? 1.0{f} : t;
    return num / (1.0{f} + t);
}}
"#
        );
    }
}

/// `e^x` for `x <= 0` by `sysid_core::net::fastmath`'s algorithm: Cody-Waite reduction,
/// a Taylor series, `2^k` from the integer's bits. In float: fdlibm's float split of ln 2,
/// the clamp that keeps `2^k` normal in float, and degree 7, whose truncation error on
/// `|r| <= ln 2 / 2` (below 1e-8) is a tenth of float's rounding.
fn exp_c(r: &Real) -> String {
    let (t, f) = (r.t(), r.f());
    let (uint, mantissa, bias, ln2_hi, ln2_lo, clamp, degree) = match r.precision {
        Precision::F64 => (
            "uint64_t",
            52,
            1023,
            "6.93147180369123816490e-1",
            "1.90821492927058770002e-10",
            -708,
            13,
        ),
        Precision::F32 => (
            "uint32_t",
            23,
            127,
            "6.9313812256e-1",
            "9.0580006145e-6",
            -87,
            7,
        ),
    };
    let factorial = |k: u64| (1..=k).product::<u64>();
    let coefficients = (0..degree)
        .rev()
        .map(|k| format!("1.0{f} / {}.0{f}", factorial(k)))
        .collect::<Vec<_>>()
        .join(", ");
    format!(
        r#"
/* e^x for x <= 0, as sysid_core::net::fastmath: Cody-Waite reduction, Taylor series to
   degree {degree}, 2^k from the integer's bits. */
static {t} gs_exp_nonpositive({t} x) {{
    const {t} LN2_HI = {ln2_hi}{f};
    const {t} LN2_LO = {ln2_lo}{f};
    const {t} LOG2_E = {log2_e};
    const {t} SHIFT = {shift};
    static const {t} C[{degree}] = {{{coefficients}}};
    {t} kd, k, r, p, scale;
    {uint} bits;
    int i;
    if (x < {clamp}.0{f}) x = {clamp}.0{f};
    kd = x * LOG2_E + SHIFT;
    memcpy(&bits, &kd, sizeof bits);
    k = kd - SHIFT;
    r = (x - k * LN2_HI) - k * LN2_LO;
    p = 1.0{f} / {last}.0{f};
    for (i = 0; i < {degree}; i++) p = p * r + C[i];
    bits = (bits + {bias}u) << {mantissa};
    memcpy(&scale, &bits, sizeof scale);
    return p * scale;
}}
"#,
        log2_e = r.num(std::f64::consts::LOG2_E),
        // 1.5 * 2^mantissa: adding it rounds to an integer held in the low mantissa bits.
        shift = r.num(1.5 * 2f64.powi(mantissa)),
        last = factorial(degree),
    )
}

/// The weights of network `name` (`NAME_W0`, `NAME_B0`, ...) and `static void name(x, out)`:
/// the forward pass of `sysid_core::net::forward`, sums in its order.
pub(super) fn network_c(c: &mut String, r: &Real, name: &str, t: &Topology, params: &[f64]) {
    let ty = r.t();
    let up = name.to_ascii_uppercase();
    let sizes = t.sizes();
    // Weights, layer by layer: row j holds output j's weights, then the biases.
    let mut at = 0;
    for (l, w) in sizes.windows(2).enumerate() {
        let (n_in, n_out) = (w[0], w[1]);
        c.push_str(&r.matrix(&format!("{up}_W{l}"), &params[at..at + n_in * n_out], n_in));
        c.push_str(&r.vector(
            &format!("{up}_B{l}"),
            &params[at + n_in * n_out..at + (n_in + 1) * n_out],
        ));
        at += (n_in + 1) * n_out;
    }
    let _ = writeln!(
        c,
        "\n/* {name}: x (scaled inputs) to out (scaled outputs). */\nstatic void {name}(const {ty} *x, {ty} *out) {{\n{}}}",
        forward_body(r, &up, t)
    );
}

/// The forward pass of a network whose weights [`network_c`] wrote as `UP_W0`, ...: the
/// layers' outputs in `a0`, `a1`, ..., the network's in `out`.
fn forward_body(r: &Real, up: &str, t: &Topology) -> String {
    let (ty, f) = (r.t(), r.f());
    let sizes = t.sizes();
    let mut c = String::new();
    for (l, w) in sizes.windows(2).enumerate() {
        let _ = writeln!(c, "    {ty} a{l}[{}];", w[1]);
    }
    let _ = writeln!(c, "    int i, j;\n    {ty} acc;");
    for (l, (w, act)) in sizes.windows(2).zip(t.activations()).enumerate() {
        let input = if l == 0 {
            "x".to_string()
        } else {
            format!("a{}", l - 1)
        };
        let apply = match act {
            Activation::Linear => "",
            Activation::Tanh => "gs_tanh",
            Activation::Logsig => "gs_logistic",
        };
        let _ = writeln!(
            c,
            "    for (j = 0; j < {}; j++) {{\n        acc = -0.0{f};\n        for (i = 0; i < {}; i++) acc += {up}_W{l}[j][i] * {input}[i];\n        a{l}[j] = {apply}({up}_B{l}[j] + acc);\n    }}",
            w[1], w[0]
        );
    }
    let last = sizes.len() - 2;
    let _ = writeln!(
        c,
        "    for (j = 0; j < {}; j++) out[j] = a{last}[j];",
        sizes[sizes.len() - 1]
    );
    c
}

/// `static void NAME_grad(x, out, dx)` for the network [`network_c`] wrote as `name`: its
/// forward pass, and the derivatives of its first output with respect to its inputs, as
/// `sysid_core::net::output_gradient` (the deltas) and `input_gradient` compute them.
pub(super) fn network_grad_c(c: &mut String, r: &Real, name: &str, t: &Topology) {
    let ty = r.t();
    let up = name.to_ascii_uppercase();
    let sizes = t.sizes();
    let last = sizes.len() - 2;
    let mut back = String::new();
    for (l, w) in sizes.windows(2).enumerate() {
        let _ = writeln!(back, "    {ty} d{l}[{}];", w[1]);
    }
    let _ = writeln!(back, "    int m;");
    let derivative = |l: usize, v: &str| match t.activations()[l] {
        Activation::Linear => "1.0".to_string(),
        Activation::Tanh => format!("(1.0 - {v} * {v})"),
        Activation::Logsig => format!("({v} * (1.0 - {v}))"),
    };
    let _ = writeln!(
        back,
        "    for (j = 0; j < {}; j++) d{last}[j] = 0.0;\n    d{last}[0] = {};",
        sizes[last + 1],
        derivative(last, &format!("a{last}[0]"))
    );
    for l in (0..last).rev() {
        let (here, next) = (sizes[l + 1], sizes[l + 2]);
        let _ = writeln!(
            back,
            "    for (i = 0; i < {here}; i++) d{l}[i] = 0.0;\n    for (m = 0; m < {next}; m++)\n        if (d{n}[m] != 0.0)\n            for (i = 0; i < {here}; i++) d{l}[i] += d{n}[m] * {up}_W{n}[m][i];\n    for (i = 0; i < {here}; i++) d{l}[i] *= {};",
            derivative(l, &format!("a{l}[i]")),
            n = l + 1
        );
    }
    let _ = writeln!(
        back,
        "    for (i = 0; i < {n_in}; i++) dx[i] = 0.0;\n    for (j = 0; j < {}; j++)\n        for (i = 0; i < {n_in}; i++) dx[i] += d0[j] * {up}_W0[j][i];",
        sizes[1],
        n_in = sizes[0]
    );
    let _ = writeln!(
        c,
        "\n/* {name}_grad: {name}'s outputs, and d(out[0])/dx. */\nstatic void {name}_grad(const {ty} *x, {ty} *out, {ty} *dx) {{\n{}{back}}}",
        forward_body(r, &up, t)
    );
}
