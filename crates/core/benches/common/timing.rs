//! Median wall-clock timing for the benches that print their own figures.

use std::time::Instant;

/// Median seconds of `f` over `n` runs.
pub fn time(n: usize, mut f: impl FnMut()) -> f64 {
    let mut runs: Vec<f64> = (0..n)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .collect();
    runs.sort_by(f64::total_cmp);
    runs[runs.len() / 2]
}
