//! Analytic Jacobians against central finite differences.

mod common;

use common::{normal_from_columns, rel_err};
use rand::RngExt;
use sysid_core::narx::SeriesParallel;
use sysid_core::narx::{Structure, StructureKind};
use sysid_core::net::{forward, output_gradient, Activation, Topology};
use sysid_core::optim::LeastSquares;
use sysid_core::rng::seeded;

const ACTS: [Activation; 3] = [Activation::Linear, Activation::Logsig, Activation::Tanh];

fn output(topo: &Topology, params: &[f64], x: &[f64], k: usize) -> f64 {
    let mut acts = vec![0.0; topo.n_neurons()];
    forward(topo, params, x, &mut acts);
    acts[topo.n_neurons() - topo.n_outputs() + k]
}

/// Largest relative error between the analytic gradient and central differences, measured
/// against the gradient's norm.
fn gradient_error(topo: &Topology, params: &[f64], x: &[f64], k: usize) -> f64 {
    let mut acts = vec![0.0; topo.n_neurons()];
    let mut delta = vec![0.0; topo.n_neurons()];
    let mut row = vec![0.0; topo.n_params()];
    forward(topo, params, x, &mut acts);
    output_gradient(topo, params, x, &acts, k, &mut delta, &mut row);
    let mut p = params.to_vec();
    let mut err2 = 0.0;
    let mut norm2 = 0.0;
    for i in 0..params.len() {
        let h = 1e-5 * params[i].abs().max(1.0);
        p[i] = params[i] + h;
        let up = output(topo, &p, x, k);
        p[i] = params[i] - h;
        let down = output(topo, &p, x, k);
        p[i] = params[i];
        let fd = (up - down) / (2.0 * h);
        err2 += (row[i] - fd).powi(2);
        norm2 += fd * fd;
    }
    (err2 / norm2).sqrt()
}

#[test]
fn network_gradient_matches_finite_differences_for_every_activation_and_depth() {
    let mut rng = seeded(7);
    for &hidden_act in &ACTS {
        for &out_act in &ACTS {
            for hidden in [vec![1], vec![3], vec![4, 3], vec![2, 3, 2]] {
                for n_out in [1, 2] {
                    let mut acts = vec![hidden_act; hidden.len()];
                    acts.push(out_act);
                    let topo = Topology::new(3, &hidden, n_out, &acts).unwrap();
                    let params = topo.init_params(&mut rng);
                    let x: Vec<f64> = (0..3).map(|_| rng.random_range(-1.0..1.0)).collect();
                    for k in 0..n_out {
                        let e = gradient_error(&topo, &params, &x, k);
                        assert!(
                            e < 1e-6,
                            "{hidden_act:?}/{out_act:?} {hidden:?} out {k}: rel err {e:e}"
                        );
                    }
                }
            }
        }
    }
}

/// Builds a small series-parallel problem for `kind` and checks `J^T J` and `J^T e`
/// against a Jacobian assembled from finite differences of the SSE's residuals.
#[test]
fn normal_equations_match_finite_differences_for_every_structure() {
    let mut rng = seeded(11);
    let n = 300;
    let u: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let y: Vec<f64> = (0..n).map(|i| (i as f64 * 0.05).sin() * 0.8).collect();
    let cases = [
        (StructureKind::Ff, vec![0], vec![]),
        (StructureKind::Ftdnn, vec![0, 1, 2, 5], vec![]),
        (StructureKind::Narx, vec![0, 1], vec![1, 2]),
        (StructureKind::NarxSp, vec![1, 2], vec![1, 3]),
    ];
    for (kind, ul, yl) in cases {
        for &act in &ACTS {
            let s = Structure::new(kind, ul.clone(), yl.clone(), 1, 1).unwrap();
            let topo =
                Topology::new(s.n_regressors(), &[3], 1, &[act, Activation::Linear]).unwrap();
            let params = topo.init_params(&mut rng);
            let problem =
                SeriesParallel::new(&s, topo.clone(), &[(vec![u.clone()], vec![y.clone()])])
                    .unwrap();
            let p = topo.n_params();
            let (mut jtj, mut jte) = (vec![0.0; p * p], vec![0.0; p]);
            let sse = problem.normal_equations(&params, &mut jtj, &mut jte);
            assert!((sse - problem.sse(&params)).abs() <= 1e-12 * sse);
            // Residual Jacobian by central differences, one column per parameter.
            let rows = problem.rows();
            let lag = s.max_lag();
            let outputs = |w: &[f64]| -> Vec<f64> {
                let mut x = vec![0.0; s.n_regressors()];
                (lag..n)
                    .map(|t| {
                        s.regressor(&[&u], &[&y], t, &mut x);
                        output(&topo, w, &x, 0)
                    })
                    .collect()
            };
            let base = outputs(&params);
            let mut cols = Vec::with_capacity(p);
            for i in 0..p {
                let mut w = params.clone();
                let h = 1e-5 * params[i].abs().max(1.0);
                w[i] += h;
                let up = outputs(&w);
                w[i] -= 2.0 * h;
                let down = outputs(&w);
                cols.push(
                    up.iter()
                        .zip(&down)
                        .map(|(a, b)| (a - b) / (2.0 * h))
                        .collect::<Vec<_>>(),
                );
            }
            let e: Vec<f64> = (0..rows).map(|r| y[lag + r] - base[r]).collect();
            let (jtj_fd, jte_fd) = normal_from_columns(&cols, &e);
            let rel = rel_err;
            assert!(
                rel(&jte, &jte_fd) < 1e-6,
                "{kind} {act:?}: J^T e rel err {:e}",
                rel(&jte, &jte_fd)
            );
            assert!(
                rel(&jtj, &jtj_fd) < 1e-6,
                "{kind} {act:?}: J^T J rel err {:e}",
                rel(&jtj, &jtj_fd)
            );
        }
    }
}
