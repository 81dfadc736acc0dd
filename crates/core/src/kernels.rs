//! Which arithmetic the training kernels use, chosen once per process: fused multiply-add
//! where the CPU has it (the default, faster), or portable unfused arithmetic whose bits are
//! the same on every x86-64 CPU.
//!
//! What the choice covers: the one-step and free-run kernels of the NARX family, the
//! sensitivity and `J^T e` updates of the state models (hybrid, neural state-space), the
//! normal-equation fold of every family (`J^T J` from blocks of Jacobian rows) and the
//! Levenberg-Marquardt solve. Under [`KernelChoice::Portable`] these run hand-written loops
//! that fix every summation order and never fuse (Rust does not contract `a * b + c`), so
//! the vector width (SSE2 or AVX2) changes the speed and not the bits. Under
//! [`KernelChoice::Native`] on a CPU with AVX2 and FMA they fuse, and the fold and the solve
//! are faer's, which picks its SIMD kernels at run time. In both, results do not depend on
//! the number of threads. Left out: the subspace start of the neural state-space model and
//! the stability checks, which are faer's decompositions under either choice. faer is built
//! without its AVX-512 kernels (pulp's `x86-v3` only), so its run-time choice is AVX2+FMA on
//! every CPU that has both: [`KernelVariant::Avx2Fma`] names faer's kernels too, and an
//! AVX-512 CPU gives the same bits as an AVX2 one.
//!
//! ```
//! use sysid_core::kernels::{self, KernelChoice, KernelVariant};
//! kernels::select(KernelChoice::Portable);
//! assert_eq!(kernels::variant(), KernelVariant::Portable);
//! kernels::select(KernelChoice::Native);
//! ```

use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU8, Ordering};

/// The kernels a user asks for (the CLI's `--kernels`, or `GIMBAL_SYSID_KERNELS`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KernelChoice {
    /// Fused multiply-add with AVX2 where the CPU has both, else the portable kernels.
    #[default]
    Native,
    /// Unfused, in a fixed order: the same bits on every x86-64 CPU. AVX2 vectors where
    /// the CPU has them.
    Portable,
    /// The portable kernels on SSE2 vectors only, as the oldest x86-64 CPU runs them: the
    /// same bits as [`KernelChoice::Portable`], slower. It exists to check that claim.
    Sse2,
}

/// The kind of kernels that trained a model, as its file records it: models trained by
/// the same variant on the same data and settings have the same bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KernelVariant {
    /// AVX2 with fused multiply-add; the bits may differ on a CPU with other features.
    Avx2Fma,
    /// Unfused, in a fixed order: the same bits on every x86-64 CPU.
    Portable,
}

/// How a kernel call runs, resolved from the choice and the CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Level {
    /// AVX2 vectors, fused multiply-add.
    Fma,
    /// AVX2 vectors, unfused.
    Avx2,
    /// The target's baseline vectors (SSE2 on x86-64), unfused.
    Baseline,
}

static CHOICE: AtomicU8 = AtomicU8::new(0);

/// Selects the kernels for everything this process trains from now on.
pub fn select(choice: KernelChoice) {
    CHOICE.store(choice as u8, Ordering::Relaxed);
}

/// The kernels selected ([`KernelChoice::Native`] unless [`select`] said otherwise).
pub fn choice() -> KernelChoice {
    match CHOICE.load(Ordering::Relaxed) {
        1 => KernelChoice::Portable,
        2 => KernelChoice::Sse2,
        _ => KernelChoice::Native,
    }
}

/// The variant that trains under the current choice on this CPU.
pub fn variant() -> KernelVariant {
    match level() {
        Level::Fma => KernelVariant::Avx2Fma,
        Level::Avx2 | Level::Baseline => KernelVariant::Portable,
    }
}

pub(crate) fn level() -> Level {
    #[cfg(target_arch = "x86_64")]
    {
        // std caches the CPUID answers; these are two loads.
        let avx2 = std::arch::is_x86_feature_detected!("avx2");
        let fma = std::arch::is_x86_feature_detected!("fma");
        match choice() {
            KernelChoice::Native if avx2 && fma => Level::Fma,
            KernelChoice::Native | KernelChoice::Portable if avx2 => Level::Avx2,
            _ => Level::Baseline,
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    Level::Baseline
}

/// `acc + a * b`, rounded once or twice: the kernels are generic over it so that one body
/// compiles to both variants.
pub(crate) trait MulAdd {
    fn mul_add(a: f64, b: f64, acc: f64) -> f64;
}

/// Two roundings, in every CPU's bits.
pub(crate) struct Unfused;

/// One rounding; only inside functions compiled with the `fma` target feature, where it
/// is one instruction (elsewhere it would be a slow library call).
pub(crate) struct Fused;

impl MulAdd for Unfused {
    #[inline(always)]
    fn mul_add(a: f64, b: f64, acc: f64) -> f64 {
        acc + a * b
    }
}

impl MulAdd for Fused {
    #[inline(always)]
    fn mul_add(a: f64, b: f64, acc: f64) -> f64 {
        a.mul_add(b, acc)
    }
}

/// A kernel whose body is generic over the multiply-add: [`run`] compiles it once per
/// [`Level`] (AVX2 with FMA, AVX2, the baseline) and calls the copy the choice and the CPU
/// allow. `body` must be `#[inline(always)]`, so that it is compiled inside each copy.
pub(crate) trait Kernel {
    type Output;
    fn body<M: MulAdd>(self) -> Self::Output;
}

/// Runs `kernel` as [`level`] says. The two unfused copies give the same bits: Rust never
/// fuses or reorders floating-point operations, so only the vector width differs.
pub(crate) fn run<K: Kernel>(kernel: K) -> K::Output {
    run_at(level(), kernel)
}

/// Runs the copy of `kernel` for `level`, or the baseline's where the CPU lacks the
/// features (which [`level`] never asks for; tests compare the copies through this).
pub(crate) fn run_at<K: Kernel>(level: Level, kernel: K) -> K::Output {
    #[cfg(target_arch = "x86_64")]
    {
        let avx2 = std::arch::is_x86_feature_detected!("avx2");
        let fma = std::arch::is_x86_feature_detected!("fma");
        match level {
            // SAFETY: the CPU has AVX2 and FMA.
            Level::Fma if avx2 && fma => return unsafe { run_fma(kernel) },
            // SAFETY: the CPU has AVX2.
            Level::Avx2 if avx2 => return unsafe { run_avx2(kernel) },
            _ => {}
        }
    }
    let _ = level;
    kernel.body::<Unfused>()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_fma<K: Kernel>(kernel: K) -> K::Output {
    kernel.body::<Fused>()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn run_avx2<K: Kernel>(kernel: K) -> K::Output {
    kernel.body::<Unfused>()
}

/// The Cholesky factor of a symmetric positive definite matrix, for one or more solves:
/// faer's under the fused kernels, a hand-written one in plain loops with a fixed order
/// under the portable ones (faer picks its kernels by the CPU).
pub(crate) enum Cholesky {
    Faer(faer::linalg::solvers::Llt<f64>),
    /// The lower factor, row-major `p x p`.
    Portable(Vec<f64>, usize),
}

impl Cholesky {
    /// Factors a row-major `p x p` matrix; `None` when it is not positive definite.
    pub(crate) fn factor(a: &[f64], p: usize) -> Option<Self> {
        if level() == Level::Fma {
            return faer::Mat::<f64>::from_fn(p, p, |i, j| a[i * p + j])
                .llt(faer::Side::Lower)
                .ok()
                .map(Cholesky::Faer);
        }
        Self::portable(a, p)
    }

    /// The hand-written factor, whatever the choice.
    fn portable(a: &[f64], p: usize) -> Option<Self> {
        let mut l = vec![0.0; p * p];
        for i in 0..p {
            for j in 0..=i {
                let (ri, rj) = (&l[i * p..i * p + j], &l[j * p..j * p + j]);
                let dot = ri.iter().zip(rj).fold(0.0, |s, (x, y)| s + x * y);
                let v = a[i * p + j] - dot;
                if i == j {
                    if !(v > 0.0 && v.is_finite()) {
                        return None;
                    }
                    l[i * p + i] = v.sqrt();
                } else {
                    l[i * p + j] = v / l[j * p + j];
                }
            }
        }
        Some(Cholesky::Portable(l, p))
    }

    /// `x` with `a x = b`.
    pub(crate) fn solve(&self, b: &[f64]) -> Vec<f64> {
        match self {
            Cholesky::Faer(llt) => {
                use faer::linalg::solvers::Solve;
                let mut x = faer::Mat::<f64>::from_fn(b.len(), 1, |i, _| b[i]);
                llt.solve_in_place(&mut x);
                (0..b.len()).map(|i| x[(i, 0)]).collect()
            }
            Cholesky::Portable(l, p) => {
                let p = *p;
                let mut x = b.to_vec();
                for i in 0..p {
                    let dot = (0..i).fold(0.0, |s, k| s + l[i * p + k] * x[k]);
                    x[i] = (x[i] - dot) / l[i * p + i];
                }
                for i in (0..p).rev() {
                    let dot = (i + 1..p).fold(0.0, |s, k| s + l[k * p + i] * x[k]);
                    x[i] = (x[i] - dot) / l[i * p + i];
                }
                x
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_and_refuses_an_indefinite_matrix() {
        let a = [4.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0];
        let b = [1.0, -2.0, 0.5];
        // The choice is global; this test only reads it, and both factors must solve.
        for x in [
            Cholesky::factor(&a, 3).unwrap().solve(&b),
            Cholesky::portable(&a, 3).unwrap().solve(&b),
        ] {
            for i in 0..3 {
                let ax: f64 = (0..3).map(|k| a[i * 3 + k] * x[k]).sum();
                assert!((ax - b[i]).abs() < 1e-14, "row {i}: {ax} vs {}", b[i]);
            }
        }
        assert!(Cholesky::factor(&[1.0, 2.0, 2.0, 1.0], 2).is_none());
    }
}
