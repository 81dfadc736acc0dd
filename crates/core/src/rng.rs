//! The one random number generator of the project.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The project's generator: ChaCha8, whose output for a given seed is fixed across platforms
/// and versions (unlike `StdRng`).
pub type Rng = ChaCha8Rng;

/// A generator for `seed`; the same seed always gives the same stream.
pub fn seeded(seed: u64) -> Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A standard normal draw (Box-Muller), so that noise needs no further dependency.
pub fn gaussian(rng: &mut Rng) -> f64 {
    use rand::RngExt;
    // 1 - u lies in (0, 1], keeping the logarithm finite.
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
