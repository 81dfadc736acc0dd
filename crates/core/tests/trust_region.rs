//! Moré's trust-region Levenberg-Marquardt (`LmStrategy::TrustRegion`) on problems from
//! Moré, Garbow and Hillstrom's test set (ACM TOMS 7, 1981), where MINPACK's `lmder`
//! converges: Rosenbrock's valley and Brown's badly scaled function.

use sysid_core::optim::{
    self, Algorithm, Control, Damping, LeastSquares, LmSettings, LmStrategy, StopRules,
};

/// A small problem given by its outputs `y(x)`, Jacobian `dy/dx` and targets `t`.
struct Small {
    targets: Vec<f64>,
    outputs: fn(&[f64]) -> Vec<f64>,
    jacobian: fn(&[f64]) -> Vec<Vec<f64>>,
}

impl LeastSquares for Small {
    fn n_params(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        self.targets.len()
    }
    fn sse(&self, x: &[f64]) -> f64 {
        let y = (self.outputs)(x);
        self.targets
            .iter()
            .zip(&y)
            .map(|(t, y)| (t - y) * (t - y))
            .sum()
    }
    fn normal_equations(&self, x: &[f64], jtj: &mut [f64], jte: &mut [f64]) -> f64 {
        let (y, j) = ((self.outputs)(x), (self.jacobian)(x));
        let p = self.n_params();
        jtj.iter_mut().for_each(|v| *v = 0.0);
        jte.iter_mut().for_each(|v| *v = 0.0);
        let mut sse = 0.0;
        for (k, row) in j.iter().enumerate() {
            let e = self.targets[k] - y[k];
            sse += e * e;
            for a in 0..p {
                jte[a] += row[a] * e;
                for b in 0..p {
                    jtj[a * p + b] += row[a] * row[b];
                }
            }
        }
        sse
    }
}

/// `e = (10 (x2 - x1^2), 1 - x1)`, from (-1.2, 1); minimum 0 at (1, 1).
fn rosenbrock() -> Small {
    Small {
        targets: vec![0.0, 1.0],
        outputs: |x| vec![10.0 * (x[0] * x[0] - x[1]), x[0]],
        jacobian: |x| vec![vec![20.0 * x[0], -10.0], vec![1.0, 0.0]],
    }
}

/// `e = (x1 - 1e6, x2 - 2e-6, x1 x2 - 2)`, from (1, 1); minimum 0 at (1e6, 2e-6). The
/// parameters differ by twelve decades, which the step's scaling `D` absorbs.
fn brown_badly_scaled() -> Small {
    Small {
        targets: vec![1e6, 2e-6, 2.0],
        outputs: |x| vec![x[0], x[1], x[0] * x[1]],
        jacobian: |x| vec![vec![1.0, 0.0], vec![0.0, 1.0], vec![x[1], x[0]]],
    }
}

fn solve(
    problem: &Small,
    start: [f64; 2],
    strategy: LmStrategy,
    damping: Damping,
) -> (Vec<f64>, usize, f64) {
    let algorithm = Algorithm::Lm(LmSettings {
        strategy,
        damping,
        ..LmSettings::default()
    });
    let rules = StopRules {
        epochs: 200,
        min_grad: 0.0,
        goal: 1e-30,
        ..StopRules::default()
    };
    let out = optim::run(problem, start.to_vec(), &algorithm, &rules, &mut |_| {
        Control::Continue
    })
    .unwrap();
    let sse = problem.sse(&out.params);
    (out.params, out.record.len() - 1, sse)
}

#[test]
fn trust_region_follows_rosenbrocks_valley_to_the_minimum() {
    let (x, epochs, sse) = solve(
        &rosenbrock(),
        [-1.2, 1.0],
        LmStrategy::TrustRegion,
        Damping::Diagonal,
    );
    eprintln!("rosenbrock: {epochs} epochs, x = {x:?}, sse {sse:e}");
    assert!(
        (x[0] - 1.0).abs() < 1e-10 && (x[1] - 1.0).abs() < 1e-10,
        "{x:?}"
    );
    assert!(epochs <= 30, "{epochs} epochs");
}

#[test]
fn trust_region_with_scaled_steps_solves_browns_badly_scaled_function() {
    let problem = brown_badly_scaled();
    let (x, epochs, sse) = solve(
        &problem,
        [1.0, 1.0],
        LmStrategy::TrustRegion,
        Damping::Diagonal,
    );
    eprintln!("brown: {epochs} epochs, x = {x:?}, sse {sse:e}");
    assert!(
        (x[0] / 1e6 - 1.0).abs() < 1e-9 && (x[1] / 2e-6 - 1.0).abs() < 1e-9,
        "{x:?}"
    );
    assert!(epochs <= 30, "{epochs} epochs");
}

/// `e = x - 3` whose Jacobian is not finite beyond x = 2.5 (as a stiff simulation's
/// sensitivities overflow while its states stay bounded).
struct OverflowingJacobian;

impl LeastSquares for OverflowingJacobian {
    fn n_params(&self) -> usize {
        1
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn sse(&self, x: &[f64]) -> f64 {
        (x[0] - 3.0) * (x[0] - 3.0)
    }
    fn normal_equations(&self, x: &[f64], jtj: &mut [f64], jte: &mut [f64]) -> f64 {
        if x[0] > 2.5 {
            jtj[0] = f64::INFINITY;
            jte[0] = f64::NAN;
            return f64::INFINITY;
        }
        jtj[0] = 1.0;
        jte[0] = 3.0 - x[0];
        self.sse(x)
    }
}

#[test]
fn levenberg_marquardt_refuses_a_point_whose_jacobian_is_not_finite() {
    let rules = StopRules {
        epochs: 50,
        min_grad: 0.0,
        ..StopRules::default()
    };
    let algorithm = Algorithm::Lm(LmSettings::default());
    let out = optim::run(
        &OverflowingJacobian,
        vec![0.0],
        &algorithm,
        &rules,
        &mut |_| Control::Continue,
    )
    .unwrap();
    // The full step lands on 3, where the Jacobian overflows: refused, mu grows, and the
    // shorter steps close in on 2.5 from below instead of stopping at once.
    assert_ne!(out.stop, optim::StopReason::NonFinite);
    let x = out.params[0];
    assert!(x <= 2.5 && x > 2.4, "{x}");
}
