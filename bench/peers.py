#!/usr/bin/env python3
"""Peers on the identical problems: the perf bench exports its data, initial weights and
results; this script solves the same problems with numpy and scipy, checks that numpy's
trainlm loop reaches our MSE, and writes the comparison into docs/PERFORMANCE.md.

    python3 bench/peers.py [--export-dir DIR]

Without --export-dir it runs `cargo bench -p sysid-core --bench perf -- --export DIR`
(CARGO_TARGET_DIR and CARGO_BUILD_JOBS are passed on). numpy and scipy are installed into
bench/.venv when the running Python lacks them. Not part of the test suite.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VENV = ROOT / "bench" / ".venv"
REPS = 3


def ensure_packages():
    try:
        import numpy  # noqa: F401
        import scipy  # noqa: F401
    except ImportError:
        python = VENV / "bin" / "python"
        if Path(sys.prefix).resolve() == VENV.resolve():
            raise
        if not python.exists():
            subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
        subprocess.run([str(python), "-m", "pip", "install", "-q", "numpy", "scipy"], check=True)
        os.execv(str(python), [str(python), *sys.argv])


ensure_packages()
import numpy as np  # noqa: E402
import scipy  # noqa: E402
from scipy.linalg import LinAlgError, cho_factor, cho_solve  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

# LM settings of our default (MATLAB trainlm), see crates/core/src/train/optim.rs.
MU, MU_DEC, MU_INC, MU_MAX = 1e-3, 0.1, 10.0, 1e10
# A scaled simulated output beyond this means divergence (freerun.rs).
DIVERGED = 1e3


class Net:
    """One tanh hidden layer, one linear output; our parameter layout (net.rs): W1 row by
    row (W1[j, i] connects input i to unit j), b1, W2, b2."""

    def __init__(self, n_in, hidden):
        self.r, self.h = n_in, hidden
        self.p = hidden * (n_in + 1) + hidden + 1

    def split(self, w):
        r, h = self.r, self.h
        return (w[: h * r].reshape(h, r), w[h * r : h * r + h],
                w[h * r + h : h * r + 2 * h], w[-1])

    def forward(self, w, x):
        w1, b1, w2, b2 = self.split(w)
        a = np.tanh(x @ w1.T + b1)
        return a, a @ w2 + b2

    def jacobian(self, w, x, a):
        """d output / d params, one row per row of x."""
        _, _, w2, _ = self.split(w)
        d = w2 * (1.0 - a * a)
        return np.hstack([(d[:, :, None] * x[:, None, :]).reshape(len(x), -1), d, a,
                          np.ones((len(x), 1))])


def trainlm(normal, sse, w0, epochs, diagonal):
    """Our LM loop (optim/algorithm.rs lm_step inside optim::run): solve (J^T J + mu D) dx = J^T e,
    accept the first step that lowers the SSE and divide mu by 10, else multiply it by 10
    up to mu_max; a failed Cholesky is a rejected step. Returns the SSE of every epoch."""
    w, mu = w0.copy(), MU
    s, jtj, jte = normal(w)
    history = [s]
    for _ in range(epochs):
        damping = np.maximum(np.diag(jtj), np.finfo(float).tiny) if diagonal else np.ones(len(w))
        while True:
            try:
                dx = cho_solve(cho_factor(jtj + np.diag(mu * damping), lower=True), jte)
                trial = w + dx
                st = sse(trial)
                if np.isfinite(st) and st < s:
                    w, mu = trial, max(mu * MU_DEC, 1e-20)
                    s, jtj, jte = normal(w)
                    break
            except LinAlgError:
                pass
            mu *= MU_INC
            if mu > MU_MAX:
                return np.array(history), w
        history.append(s)
    return np.array(history), w


def median_time(f):
    f()
    times = []
    for _ in range(REPS):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return sorted(times)[REPS // 2]


def series_parallel(d, ours):
    x, t = np.load(d / "sp_X.npy"), np.load(d / "sp_t.npy")
    w0, mse_ours = np.load(d / "sp_w0.npy"), np.load(d / "sp_mse.npy")
    net = Net(x.shape[1], ours["hidden"])
    n = len(t)

    def sse(w):
        e = t - net.forward(w, x)[1]
        return e @ e

    def normal(w):
        a, y = net.forward(w, x)
        e = t - y
        j = net.jacobian(w, x, a)
        return e @ e, j.T @ j, j.T @ e

    epochs = ours["epochs"]
    history, _ = trainlm(normal, sse, w0, epochs, diagonal=False)
    np_epoch = median_time(lambda: trainlm(normal, sse, w0, epochs, False)) / epochs

    # scipy's MINPACK LM on residuals y - t: its own steps, a fixed evaluation budget.
    fun = lambda w: net.forward(w, x)[1] - t  # noqa: E731
    jac = lambda w: net.jacobian(w, x, net.forward(w, x)[0])  # noqa: E731
    budget = dict(method="lm", max_nfev=3 * epochs, ftol=1e-15, xtol=1e-15, gtol=1e-15)
    res = least_squares(fun, w0, jac=jac, **budget)
    sp_total = median_time(lambda: least_squares(fun, w0, jac=jac, **budget))
    # What users feel: our time to reach scipy's final MSE, from the exported long runs
    # (MSE and elapsed seconds at every epoch) of each LM strategy.
    target = 2 * res.cost / n
    reach = {}
    for strategy in ("schedule", "trust-region"):
        curve = np.load(d / f"sp_reach_{strategy}.npy")
        hit = np.nonzero(curve[:, 0] <= target)[0]
        reach[strategy] = (int(hit[0]), float(curve[hit[0], 1])) if len(hit) else (None, float(curve[-1, 1]))
    return {
        "n": n, "p": net.p,
        "mse_ours": mse_ours[-1], "mse_numpy": history[-1] / n,
        "ours_s": ours["epoch_s"], "numpy_s": np_epoch,
        "scipy_s": sp_total / res.njev, "scipy_njev": res.njev, "scipy_nfev": res.nfev,
        "scipy_mse": 2 * res.cost / n, "epochs": epochs,
        "scipy_total_s": sp_total, "reach": reach, "reach_epochs": ours["reach_epochs"],
    }


def free_run(d, ours):
    u, y, w0 = np.load(d / "fr_u.npy"), np.load(d / "fr_y.npy"), np.load(d / "fr_w0.npy")
    mse_ours = np.load(d / "fr_mse.npy")
    in_lags, out_lags = np.array(ours["input_lags"]), np.array(ours["output_lags"])
    lag = max(in_lags.max(), out_lags.max())
    net = Net(len(in_lags) + len(out_lags), ours["hidden"])
    n_res = len(u) - lag

    def simulate(w, sensitivities):
        """Simulation from the measured first `lag` outputs (their sensitivities are zero),
        as freerun.rs; with sensitivities, also the forward sensitivities (RTRL)."""
        w1, _, _, _ = net.split(w)
        sim = y.copy()
        s = np.zeros((len(u), net.p)) if sensitivities else None
        for k in range(lag, len(u)):
            x = np.concatenate([u[k - in_lags], sim[k - out_lags]])[None, :]
            a, out = net.forward(w, x)
            out = out[0]
            if not (np.isfinite(out) and abs(out) < DIVERGED):
                return None, None
            sim[k] = out
            if sensitivities:
                row = net.jacobian(w, x, a)[0]
                dx = (net.split(w)[2] * (1.0 - a[0] * a[0])) @ w1
                fed = k - out_lags >= lag
                row += dx[len(in_lags):][fed] @ s[k - out_lags[fed]]
                s[k] = row
        return y[lag:] - sim[lag:], (s[lag:] if sensitivities else None)

    def sse(w):
        e, _ = simulate(w, False)
        return np.inf if e is None else e @ e

    def normal(w):
        e, s = simulate(w, True)
        if e is None:
            return np.inf, np.zeros((net.p, net.p)), np.zeros(net.p)
        return e @ e, s.T @ s, s.T @ e

    epochs = ours["epochs"]
    history, _ = trainlm(normal, sse, w0, epochs, diagonal=True)
    np_epoch = median_time(lambda: trainlm(normal, sse, w0, epochs, True)) / epochs
    return {
        "n": n_res, "p": net.p,
        "mse_ours": mse_ours[-1], "mse_numpy": history[-1] / n_res,
        "ours_s": ours["epoch_s"], "numpy_s": np_epoch, "epochs": epochs,
    }


def rel(a, b):
    return abs(a - b) / abs(b)


def table(sp, fr, threads):
    ms = lambda s: f"{s * 1e3:.3f} ms"  # noqa: E731
    lines = [
        f"Run {time.strftime('%Y-%m-%d %H:%M')}; numpy {np.__version__}, scipy "
        f"{scipy.__version__}, Python {sys.version.split()[0]}; ours on {threads} rayon threads.",
        "",
        "| problem | tool | time per iteration | ratio to ours | MSE after the budget | check |",
        "|---|---|---|---|---|---|",
    ]
    sp_ok = rel(sp["mse_ours"], sp["mse_numpy"]) <= 1e-9
    fr_ok = rel(fr["mse_ours"], fr["mse_numpy"]) <= 1e-9
    sp_name = f"narx-sp 2/2+2, {sp['n']} rows, p={sp['p']}"
    fr_name = f"narx 5/5+5 free run, {fr['n']} samples, p={fr['p']}"
    lines += [
        f"| {sp_name} | gimbal-sysid trainlm, {sp['epochs']} epochs | {ms(sp['ours_s'])} | 1 "
        f"| {sp['mse_ours']:.12e} | |",
        f"| {sp_name} | numpy, the same trainlm loop | {ms(sp['numpy_s'])} "
        f"| {sp['numpy_s'] / sp['ours_s']:.1f}x | {sp['mse_numpy']:.12e} "
        f"| rel. diff {rel(sp['mse_ours'], sp['mse_numpy']):.1e}: {'ok' if sp_ok else 'FAILS'} (<= 1e-9) |",
        f"| {sp_name} | scipy least_squares lm, {sp['scipy_nfev']} f / {sp['scipy_njev']} J evals "
        f"| {ms(sp['scipy_s'])} per J eval | {sp['scipy_s'] / sp['ours_s']:.1f}x "
        f"| {sp['scipy_mse']:.12e} | its own steps: not compared; target >= 30x: "
        f"{'met' if sp['scipy_s'] / sp['ours_s'] >= 30 else 'missed'} |",
    ]
    for strategy, (epoch, t) in sp["reach"].items():
        if epoch is None:
            lines.append(
                f"| {sp_name} | gimbal-sysid LM {strategy}: to scipy's final MSE | not reached in "
                f"{sp['reach_epochs']} epochs ({ms(t)}) | | | target >= 30x: missed |")
        else:
            ratio = sp["scipy_total_s"] / t
            lines.append(
                f"| {sp_name} | gimbal-sysid LM {strategy}: to scipy's final MSE | {ms(t)} "
                f"({epoch} epochs) | scipy {ms(sp['scipy_total_s'])}: {ratio:.1f}x "
                f"| <= {sp['scipy_mse']:.12e} | target >= 30x: {'met' if ratio >= 30 else 'missed'} |")
    lines += [
        f"| {fr_name} | gimbal-sysid trainlm (diagonal damping), {fr['epochs']} epochs "
        f"| {ms(fr['ours_s'])} | 1 | {fr['mse_ours']:.12e} | |",
        f"| {fr_name} | numpy RTRL, the same trainlm loop | {ms(fr['numpy_s'])} "
        f"| {fr['numpy_s'] / fr['ours_s']:.1f}x | {fr['mse_numpy']:.12e} "
        f"| rel. diff {rel(fr['mse_ours'], fr['mse_numpy']):.1e}: {'ok' if fr_ok else 'FAILS'} (<= 1e-9) |",
    ]
    return "\n".join(lines), sp_ok and fr_ok


def write_doc(text):
    doc = ROOT / "docs" / "PERFORMANCE.md"
    begin, end = "<!-- peers:begin -->", "<!-- peers:end -->"
    old = doc.read_text() if doc.exists() else f"# Performance\n\n{begin}\n{end}\n"
    head, rest = old.split(begin, 1)
    _, tail = rest.split(end, 1)
    doc.write_text(f"{head}{begin}\n{text}\n{end}{tail}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--export-dir", type=Path, help="use this export instead of running cargo")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        d = args.export_dir or Path(tmp)
        if args.export_dir is None:
            subprocess.run(["cargo", "bench", "-p", "sysid-core", "--bench", "perf", "--",
                            "--export", str(d)], cwd=ROOT, check=True)
        ours = json.loads((d / "ours.json").read_text())
        sp = series_parallel(d, {**ours["sp"], "reach_epochs": ours["reach_epochs"]})
        fr = free_run(d, ours["fr"])
    text, ok = table(sp, fr, ours["threads"])
    print(text)
    write_doc(text)
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
