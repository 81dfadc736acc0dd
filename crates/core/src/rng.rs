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
