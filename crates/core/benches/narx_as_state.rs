//! Is NARX's own free-run kernel (RTRL over the output lags, `narx::FreeRun`) worth keeping
//! beside the generic simulation-error problem of the state models (`ssm::Simulation`)?
//!
//! The same NARX network is written here as a state model: the state holds the current
//! simulated output and the lagged inputs and outputs, the step shifts them and computes the
//! next output (the record's input is given a second time, one sample ahead, since a NARX
//! output depends on the input of its own sample and a state model's output only on its
//! state). Both
//! problems must give the same SSE, `J^T J` and `J^T e` (checked first); then both are timed.
//!
//! `cargo bench -p sysid-core --bench narx_as_state`. Prints medians over repeats.

#[path = "common/timing.rs"]
mod timing;

// Shared with the other benches; this one needs only the free-run case.
#[allow(dead_code)]
#[path = "common/problems.rs"]
mod problems;

use problems::free_run_case;
use sysid_core::net::{self, Topology};
use sysid_core::optim::LeastSquares;
use sysid_core::ssm::{Scratch, SimRecord, Simulation, StateModel};
use timing::time;

/// A NARX network with input lags `0..=d` and output lags `1..=d` as a state model. State:
/// `[y(n), u(n), u(n-1), ..., u(n-d), y(n-1), ..., y(n-d)]`; the inputs at sample `n` are
/// `u(n)` and `u(n+1)`.
struct NarxState {
    topology: Topology,
    d: usize,
}

impl NarxState {
    fn nx(&self) -> usize {
        1 + (self.d + 1) + self.d
    }

    /// The regressor of the next output from the state and the next input:
    /// `[u(n+1), u(n), ..., u(n-d+1), y(n), ..., y(n-d+1)]`.
    fn regressor(&self, x: &[f64], u_next: f64, z: &mut [f64]) {
        let d = self.d;
        z[0] = u_next;
        z[1..=d].copy_from_slice(&x[1..=d]);
        z[d + 1] = x[0];
        z[d + 2..].copy_from_slice(&x[d + 2..2 * d + 1]);
    }

    /// The state index that regressor entry `r` reads, or `None` for the input.
    fn source(&self, r: usize) -> Option<usize> {
        let d = self.d;
        match r {
            0 => None,
            r if r <= d => Some(r),
            r if r == d + 1 => Some(0),
            r => Some(r),
        }
    }
}

impl StateModel for NarxState {
    type Setup = ();
    fn n_states(&self) -> usize {
        self.nx()
    }
    fn n_inputs(&self) -> usize {
        2
    }
    fn n_outputs(&self) -> usize {
        1
    }
    fn n_params(&self) -> usize {
        self.topology.n_params()
    }
    fn history(&self) -> Option<usize> {
        Some(self.d)
    }
    fn setup(&self, _: &[f64], _: f64, _: bool) -> Option<()> {
        Some(())
    }

    fn initial(
        &self,
        _: &(),
        params: &[f64],
        u: &[Vec<f64>],
        y: &[Vec<f64>],
        start: usize,
        x0: &mut [f64],
        dx0: Option<&mut [f64]>,
    ) {
        // Measured lags.
        let d = self.d;
        for i in 0..=d {
            x0[1 + i] = u[0][start - i];
        }
        for j in 1..=d {
            x0[d + 1 + j] = y[0][start - j];
        }
        // y(start): the first simulated output, from measured lags only.
        let t = &self.topology;
        let mut z = vec![0.0; t.sizes()[0]];
        z[..=d].copy_from_slice(&x0[1..=d + 1]);
        z[d + 1..].copy_from_slice(&x0[d + 2..]);
        let mut acts = vec![0.0; t.n_neurons()];
        net::forward(t, params, &z, &mut acts);
        x0[0] = acts[t.n_neurons() - 1];
        if let Some(dx0) = dx0 {
            let np = params.len();
            dx0.fill(0.0);
            let mut delta = vec![0.0; t.n_neurons()];
            net::output_gradient(t, params, &z, &acts, 0, &mut delta, &mut dx0[..np]);
        }
    }

    fn step(
        &self,
        _: &(),
        params: &[f64],
        x: &[f64],
        u: &[f64],
        next: &mut [f64],
        jac: Option<(&mut [f64], &mut [f64])>,
        _: &mut Scratch,
    ) {
        let (t, d, nx) = (&self.topology, self.d, self.nx());
        let mut z = [0.0; 64];
        let z = &mut z[..t.sizes()[0]];
        self.regressor(x, u[1], z);
        let mut acts = [0.0; 64];
        let acts = &mut acts[..t.n_neurons()];
        net::forward(t, params, z, acts);
        // Shift: u(n+1) in, the oldest input and output out.
        next[1] = u[1];
        next[2..=d + 1].copy_from_slice(&x[1..=d]);
        next[d + 2] = x[0];
        next[d + 3..].copy_from_slice(&x[d + 2..2 * d + 1]);
        next[0] = acts[t.n_neurons() - 1];
        let Some((fx, fp)) = jac else {
            return;
        };
        let np = params.len();
        fx.fill(0.0);
        fp.fill(0.0);
        for i in 2..=d + 1 {
            fx[i * nx + i - 1] = 1.0;
        }
        fx[(d + 2) * nx] = 1.0;
        for i in d + 3..nx {
            fx[i * nx + i - 1] = 1.0;
        }
        let mut delta = [0.0; 64];
        let delta = &mut delta[..t.n_neurons()];
        net::output_gradient(t, params, z, acts, 0, delta, &mut fp[..np]);
        let mut dz = [0.0; 64];
        let dz = &mut dz[..z.len()];
        net::input_gradient(t, params, delta, dz);
        for (r, &g) in dz.iter().enumerate() {
            if let Some(s) = self.source(r) {
                fx[s] += g;
            }
        }
    }

    fn input_jacobian(
        &self,
        _: &(),
        params: &[f64],
        x: &[f64],
        u: &[f64],
        fu: &mut [f64],
        _: &mut Scratch,
    ) {
        // u(n+1) enters the shift register; u(n) the network's first regressor.
        let t = &self.topology;
        let mut z = [0.0; 64];
        let z = &mut z[..t.sizes()[0]];
        self.regressor(x, u[1], z);
        let (mut acts, mut delta, mut dz) = ([0.0; 64], [0.0; 64], [0.0; 64]);
        let (acts, delta, dz) = (
            &mut acts[..t.n_neurons()],
            &mut delta[..t.n_neurons()],
            &mut dz[..z.len()],
        );
        net::forward(t, params, z, acts);
        let mut row = vec![0.0; params.len()];
        net::output_gradient(t, params, z, acts, 0, delta, &mut row);
        net::input_gradient(t, params, delta, dz);
        fu.fill(0.0);
        fu[1] = dz[0];
        fu[2 + 1] = 1.0;
    }

    fn output(
        &self,
        _: &Self::Setup,
        _: &[f64],
        x: &[f64],
        y: &mut [f64],
        jac: Option<(&mut [f64], &mut [f64])>,
        _: &mut Scratch,
    ) {
        y[0] = x[0];
        if let Some((hx, hp)) = jac {
            hx.fill(0.0);
            hx[0] = 1.0;
            hp.fill(0.0);
        }
    }
}

fn main() {
    // The thesis's parallel narx (5 tanh hidden, 5+5 delays) on 3500 samples, as lm_epoch.
    let d = 5;
    let case = free_run_case(&[5], d, 3500);
    let rtrl = case.free_run();
    let model = NarxState {
        topology: case.topology.clone(),
        d,
    };
    let (u, y) = (&case.record.0[0], &case.record.1[0]);
    // The input one sample ahead (the last sample's is never used).
    let mut ahead = u[1..].to_vec();
    ahead.push(0.0);
    let records = [SimRecord {
        u: vec![u.clone(), ahead],
        y: vec![y.clone()],
        fs: 1.0,
    }];
    let generic = Simulation::full(&model, &records, 0);
    let p = &case.params;
    let np = p.len();
    let normal = |problem: &dyn LeastSquares| {
        let (mut jtj, mut jte) = (vec![0.0; np * np], vec![0.0; np]);
        let sse = problem.normal_equations(p, &mut jtj, &mut jte);
        (sse, jtj, jte)
    };
    let (a, b) = (normal(&rtrl), normal(&generic));
    let rel = |x: &[f64], y: &[f64]| {
        let scale = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        x.iter()
            .zip(y)
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()))
            / scale
    };
    let (d_sse, d_jtj, d_jte) = ((a.0 - b.0).abs() / a.0, rel(&a.1, &b.1), rel(&a.2, &b.2));
    println!(
        "narx 5h 5+5d 3500 free-run, {np} parameters: the two problems agree to SSE {d_sse:.1e}, J^T J {d_jtj:.1e}, J^T e {d_jte:.1e} (relative)"
    );
    assert!(
        d_sse < 1e-10 && d_jtj < 1e-8 && d_jte < 1e-8,
        "the state-model form is not the same problem"
    );
    for (name, problem) in [
        ("narx::FreeRun (RTRL)", &rtrl as &dyn LeastSquares),
        ("ssm::Simulation (generic)", &generic),
    ] {
        let (mut jtj, mut jte) = (vec![0.0; np * np], vec![0.0; np]);
        let ne = time(30, || {
            problem.normal_equations(p, &mut jtj, &mut jte);
        });
        let sse = time(30, || {
            problem.sse(p);
        });
        println!(
            "{name:<28} normal equations {:.2} ms, sse {:.3} ms",
            ne * 1e3,
            sse * 1e3
        );
    }
}
