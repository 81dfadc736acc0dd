#!/usr/bin/env python3
"""Peer benchmark: jax-sysid 1.1.0 residual-RNN state-space model on Silverbox, with the split
and test rule of docs/real-data.md section 1 (train [40650,105712), init window 50).

    python3 bench/jax_silverbox.py [--seed 2] [--epochs 2000] [--adam-epochs 0] [--json PATH]

Model (the residual RNN of the jax-sysid README, tanh instead of its sigmoid):
    x+ = A x + B u + W3 tanh(W1 x + W2 u + b1) + b2,    y = C x + W5 tanh(W4 x + b3) + b4
4 states, 8 hidden units in each network; loss rho_x0 = rho_th = 1e-4 as in the README. Prints
one JSON line. jax, jax-sysid and pinned numpy/scipy are installed into bench/.venv-jax on first
use and the script re-executes itself there. Not part of the test suite.
"""

import argparse
import contextlib
import io
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VENV = ROOT / "bench" / ".venv-jax"
PINS = ["jax==0.4.31", "jaxlib==0.4.31", "jax-sysid==1.1.0", "numpy==1.26.4", "scipy==1.13.1"]
DATA = ROOT.parent / "shared" / "data" / "silverbox.csv"
FS = 610.35
TRAIN = (40650, 105712)
TESTS = {"arrow_full_mV": (100, 40575), "arrow_noextrap_mV": (100, 32100),
         "multisine_mV": (105712, 127400)}
INIT = 50
NX, NH = 4, 8


def ensure_venv():
    """Run inside bench/.venv-jax so the pinned versions are the ones timed."""
    if Path(sys.prefix).resolve() == VENV.resolve():
        return
    python = VENV / "bin" / "python"
    marker = VENV / ".installed"  # written only after a complete install
    if not marker.exists():
        if not python.exists():
            subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
        subprocess.run([str(python), "-m", "pip", "install", "-q", *PINS], check=True)
        marker.write_text("\n".join(PINS) + "\n")
    os.execv(str(python), [str(python), str(Path(__file__).resolve()), *sys.argv[1:]])


ensure_venv()
# CPU only, before jax is imported (jax-sysid would also select CPU inside fit()).
os.environ["JAX_PLATFORMS"] = "cpu"
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from jax_sysid.models import Model  # noqa: E402
from jax_sysid.utils import standard_scale  # noqa: E402

jax.config.update("jax_enable_x64", True)


def state_fcn(x, u, params):  # jax-sysid passes params by keyword
    A, B, C, W1, W2, W3, b1, b2, W4, W5, b3, b4 = params
    return A @ x + B @ u + W3 @ jnp.tanh(W1 @ x + W2 @ u + b1) + b2


def output_fcn(x, u, params):
    A, B, C, W1, W2, W3, b1, b2, W4, W5, b3, b4 = params
    return C @ x + W5 @ jnp.tanh(W4 @ x + b3) + b4


def init_params(seed, nu, ny):
    """The README's initialisation (A = 0.5 I, small random weights, zero biases)."""
    rng = np.random.RandomState(seed)
    return [0.5 * np.eye(NX), 0.1 * rng.randn(NX, nu), 0.1 * rng.randn(ny, NX),
            0.1 * rng.randn(NH, NX), 0.5 * rng.randn(NH, nu), 0.5 * rng.randn(NX, NH),
            np.zeros(NH), np.zeros(NX),
            0.5 * rng.randn(NH, NX), 0.5 * rng.randn(ny, NH), np.zeros(NH), np.zeros(ny)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--epochs", type=int, default=2000, help="L-BFGS-B max function evaluations")
    ap.add_argument("--adam-epochs", type=int, default=0)
    ap.add_argument("--json", type=Path, help="also write the JSON result here")
    args = ap.parse_args()

    header = DATA.open().readline().strip().split(",")
    data = np.loadtxt(DATA, delimiter=",", skiprows=1)
    ucols = [i for i, h in enumerate(header) if h.startswith("u")]
    ycols = [i for i, h in enumerate(header) if h.startswith("y")]
    U, Y = data[:, ucols], data[:, ycols]

    # Standard scaling with the training part's mean/std, applied to the whole record.
    _, umean, ugain = standard_scale(U[slice(*TRAIN)])
    _, ymean, ygain = standard_scale(Y[slice(*TRAIN)])
    Us, Ys = (U - umean) * ugain, (Y - ymean) * ygain

    model = Model(NX, Y.shape[1], U.shape[1], state_fcn=state_fcn, output_fcn=output_fcn,
                  Ts=1.0 / FS)
    model.init(params=init_params(args.seed, U.shape[1], Y.shape[1]))
    model.loss(rho_x0=1e-4, rho_th=1e-4)
    # iprint=-1: no progress bar (it would also evaluate the loss again inside the timed loop).
    model.optimization(adam_epochs=args.adam_epochs, lbfgs_epochs=args.epochs, iprint=-1)

    log = io.StringIO()  # fit() prints " L-BFGS-B done in N iterations."; keep stdout for JSON
    with contextlib.redirect_stdout(log):
        t = time.perf_counter()
        model.fit(Ys[slice(*TRAIN)], Us[slice(*TRAIN)])
        train_s = time.perf_counter() - t
    sys.stderr.write(log.getvalue())
    m = re.search(r"L-BFGS-B done in (\d+) iterations", log.getvalue())

    result = {"tool": "jax-sysid 1.1.0", "jax": jax.__version__, "seed": args.seed,
              "epochs": args.epochs, "adam_epochs": args.adam_epochs, "nx": NX, "hidden": NH,
              "train_s": round(train_s, 3), "t_solve_s": round(float(model.t_solve), 3),
              "lbfgs_iterations": int(m.group(1)) if m else None,
              "train_loss": float(model.Jopt), "cpu_count": os.cpu_count()}
    for key, (a, b) in TESTS.items():
        # Initial state from the init window only (EKF + RTS smoother, as in jax-sysid's
        # residual-RNN example), then simulate the whole range and score samples INIT..end.
        x0 = model.learn_x0(Us[a:a + INIT], Ys[a:a + INIT], RTS_epochs=10, verbosity=False)
        ys, _ = model.predict(x0, Us[a:b])
        yhat = np.asarray(ys) / ygain + ymean
        e = yhat[INIT:] - Y[a + INIT:b]
        result[key] = round(1000.0 * float(np.sqrt(np.mean(e ** 2))), 4) if np.all(
            np.isfinite(e)) else None

    line = json.dumps(result)
    print(line)
    if args.json:
        args.json.write_text(line + "\n")


if __name__ == "__main__":
    main()
