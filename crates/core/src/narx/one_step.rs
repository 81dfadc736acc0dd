//! The one-step (series-parallel) regression problem of a NARX-family network, with its
//! hand-written kernels: blocked forward and backward passes that build `J^T J` chunk by
//! chunk (the numerical core we must be faster than anything off the shelf at).

use super::structure::Structure;
use super::ScaledRecord;
use crate::error::{CoreError, Result};
use crate::kernels::{self, Kernel, Level, MulAdd};
use crate::net::{self, Activation, Topology};
use crate::optim::{LeastSquares, SampleVisitor};
use rayon::prelude::*;
use std::sync::Mutex;

/// Series-parallel regression: a fixed regressor matrix (scaled, one row per sample) and
/// scaled targets. Every structure trains this way in one-step mode.
pub struct SeriesParallel {
    topology: Topology,
    /// Regressors column by column (`padded` entries each, zeros past `rows`), so that the
    /// kernels read a block of consecutive samples as contiguous columns.
    x: Vec<f64>,
    /// Targets, one column per output, the same layout.
    t: Vec<f64>,
    rows: usize,
    /// `rows` rounded up to whole blocks.
    padded: usize,
    /// Hidden activations (one-hidden-layer networks) at the parameters of the last `sse`.
    /// LM evaluates the normal equations at its accepted trial point, so that pass needs no
    /// activation function; the price is `rows x hidden` values of memory.
    cache: Mutex<HiddenCache>,
}

#[derive(Default)]
struct HiddenCache {
    /// Empty while `acts` belongs to no parameters.
    params: Vec<f64>,
    acts: Vec<f64>,
}

/// Samples per parallel chunk. Fixed, so that the reduction order and thus every result is
/// the same for any number of threads.
const CHUNK_ROWS: usize = 2048;
/// Samples per block: the kernels work block by block, vectorised across its samples, and
/// a block's Jacobian (`n_params` columns) stays in L1. Divides `CHUNK_ROWS`.
const BLOCK: usize = 64;
/// Interleaved partial sums per dot product over a block, so that it vectorises; the
/// summation order is fixed by the code, not by the vector width.
const LANES: usize = 4;

type Col = [f64; BLOCK];

fn col(v: &[f64], i: usize) -> &Col {
    v[i * BLOCK..(i + 1) * BLOCK]
        .try_into()
        .expect("a whole block")
}

fn col_mut(v: &mut [f64], i: usize) -> &mut Col {
    (&mut v[i * BLOCK..(i + 1) * BLOCK])
        .try_into()
        .expect("a whole block")
}

type Lanes = [f64; LANES];

fn sum_lanes(s: Lanes) -> f64 {
    (s[0] + s[1]) + (s[2] + s[3])
}

/// Dot product over a block, as `LANES` partial sums: callers keep adding partial sums
/// and reduce once per chunk, and so never make the compiler vectorise a reduction across
/// entries instead of across samples.
#[inline(always)]
fn dot_lanes<M: MulAdd>(a: &Col, b: &Col) -> Lanes {
    let mut s = [0.0; LANES];
    for (ca, cb) in a.chunks_exact(LANES).zip(b.chunks_exact(LANES)) {
        for ((s, x), y) in s.iter_mut().zip(ca).zip(cb) {
            *s = M::mul_add(*x, *y, *s);
        }
    }
    s
}

/// Four [`dot_lanes`] sharing `a`, each summed exactly as `dot_lanes` sums it.
#[inline(always)]
fn dot4_lanes<M: MulAdd>(a: &Col, b: [&Col; 4]) -> [Lanes; 4] {
    let mut s = [[0.0; LANES]; 4];
    for r in (0..BLOCK).step_by(LANES) {
        let ca = &a[r..r + LANES];
        for (sm, bm) in s.iter_mut().zip(&b) {
            for ((s, x), y) in sm.iter_mut().zip(ca).zip(&bm[r..r + LANES]) {
                *s = M::mul_add(*x, *y, *s);
            }
        }
    }
    s
}

#[inline(always)]
fn add_lanes(acc: &mut Lanes, s: Lanes) {
    acc.iter_mut().zip(s).for_each(|(a, s)| *a += s);
}

/// Adds the upper triangle of `cols^T cols` to `acc` (`q x q` partial sums, row-major),
/// where `cols` holds `q` columns of one block. Hand-written rather than a faer call: the
/// matrices are tiny (a block by 16 or so) and this is called once per block.
#[inline(always)]
fn add_gram_upper<M: MulAdd>(cols: &[f64], q: usize, acc: &mut [Lanes]) {
    for i in 0..q {
        let ci = col(cols, i);
        let row = &mut acc[i * q..(i + 1) * q];
        let mut j = i;
        while j + 4 <= q {
            let s = dot4_lanes::<M>(
                ci,
                [
                    col(cols, j),
                    col(cols, j + 1),
                    col(cols, j + 2),
                    col(cols, j + 3),
                ],
            );
            row[j..j + 4]
                .iter_mut()
                .zip(s)
                .for_each(|(a, s)| add_lanes(a, s));
            j += 4;
        }
        for (jj, a) in row.iter_mut().enumerate().skip(j) {
            add_lanes(a, dot_lanes::<M>(ci, col(cols, jj)));
        }
    }
}

/// A network with one hidden layer, the common case, its parameters split by role.
struct Shallow<'a> {
    n_in: usize,
    n_hidden: usize,
    w1: &'a [f64],
    b1: &'a [f64],
    w2: &'a [f64],
    b2: &'a [f64],
    f1: Activation,
    f2: Activation,
}

/// The network at given parameters, as the block kernels see it.
enum Net<'a> {
    /// Fused forward pass and gradient, vectorised across a block's samples.
    Shallow(Shallow<'a>),
    /// Any depth: [`net::forward`] and [`net::output_gradient`] sample by sample.
    Deep(&'a [f64]),
}

/// Per-thread buffers of the block kernels.
struct Workspace {
    /// Activations of one block: `[neuron][sample]` (shallow: hidden layer only) or
    /// `[sample][neuron]` (deep).
    acts: Vec<f64>,
    /// Jacobian columns of one block, then the residuals as a last column.
    cols: Vec<f64>,
    y: Col,
    scratch: Scratch,
}

/// Per-sample buffers of the deep path.
struct Scratch {
    x: Vec<f64>,
    delta: Vec<f64>,
    row: Vec<f64>,
}

impl SeriesParallel {
    /// Builds the regressors of every record in `records` (scaled inputs and outputs per
    /// channel); rows start at each record's `max_lag`, so no regressor crosses a record
    /// boundary.
    pub fn new(
        structure: &Structure,
        topology: Topology,
        records: &[ScaledRecord],
    ) -> Result<Self> {
        let lag = structure.max_lag();
        let n_reg = structure.n_regressors();
        let n_out = structure.n_outputs();
        let rows: usize = records
            .iter()
            .map(|(u, _)| u[0].len().saturating_sub(lag))
            .sum();
        if rows == 0 {
            return Err(CoreError::InvalidData(format!(
                "no sample has a full regressor: the delays need more than {lag} samples per record"
            )));
        }
        let padded = rows.div_ceil(BLOCK) * BLOCK;
        let mut x = vec![0.0; padded * n_reg];
        let mut t = vec![0.0; padded * n_out];
        let mut reg = vec![0.0; n_reg];
        let mut r = 0;
        for (u, y) in records {
            let u_refs: Vec<&[f64]> = u.iter().map(|c| &c[..]).collect();
            let y_refs: Vec<&[f64]> = y.iter().map(|c| &c[..]).collect();
            for n in lag..u[0].len() {
                structure.regressor(&u_refs, &y_refs, n, &mut reg);
                for (i, &v) in reg.iter().enumerate() {
                    x[i * padded + r] = v;
                }
                for (k, c) in y.iter().enumerate() {
                    t[k * padded + r] = c[n];
                }
                r += 1;
            }
        }
        Ok(SeriesParallel {
            topology,
            x,
            t,
            rows,
            padded,
            cache: Mutex::default(),
        })
    }

    /// Number of regressor rows: samples from each record's `max_lag` on, over all records.
    pub fn rows(&self) -> usize {
        self.rows
    }

    fn n_chunks(&self) -> usize {
        self.rows.div_ceil(CHUNK_ROWS)
    }

    /// First sample of each block of chunk `c`.
    fn blocks(&self, c: usize) -> impl Iterator<Item = usize> {
        (c * CHUNK_ROWS..((c + 1) * CHUNK_ROWS).min(self.rows)).step_by(BLOCK)
    }

    fn x_col(&self, i: usize, r0: usize) -> &Col {
        col(&self.x[i * self.padded + r0..], 0)
    }

    fn t_col(&self, k: usize, r0: usize) -> &Col {
        col(&self.t[k * self.padded + r0..], 0)
    }

    fn row_x(&self, r: usize, x: &mut [f64]) {
        for (i, v) in x.iter_mut().enumerate() {
            *v = self.x[i * self.padded + r];
        }
    }

    fn net<'a>(&self, params: &'a [f64]) -> Net<'a> {
        let sizes = self.topology.sizes();
        if sizes.len() != 3 {
            return Net::Deep(params);
        }
        let (n_in, n_hidden, n_out) = (sizes[0], sizes[1], sizes[2]);
        let (w1, rest) = params.split_at(n_in * n_hidden);
        let (b1, rest) = rest.split_at(n_hidden);
        let (w2, b2) = rest.split_at(n_hidden * n_out);
        let f = self.topology.activations();
        Net::Shallow(Shallow {
            n_in,
            n_hidden,
            w1,
            b1,
            w2,
            b2,
            f1: f[0],
            f2: f[1],
        })
    }

    /// Length of one block's activations in [`Workspace::acts`] and the cache.
    fn block_acts_len(&self) -> usize {
        match self.topology.sizes() {
            [_, h, _] => h * BLOCK,
            _ => self.topology.n_neurons() * BLOCK,
        }
    }

    fn workspace(&self) -> Workspace {
        let topo = &self.topology;
        Workspace {
            acts: vec![0.0; self.block_acts_len()],
            cols: vec![0.0; (topo.n_params() + 1) * BLOCK],
            y: [0.0; BLOCK],
            scratch: Scratch {
                x: vec![0.0; topo.n_inputs()],
                delta: vec![0.0; topo.n_neurons()],
                row: vec![0.0; topo.n_params()],
            },
        }
    }

    /// Forward pass of the block starting at sample `r0` up to the last hidden layer (deep:
    /// every layer) into `acts`.
    #[inline(always)]
    fn forward_block(&self, net: &Net, r0: usize, acts: &mut [f64], x: &mut [f64]) {
        match net {
            Net::Shallow(s) => {
                // Each sample sums in the order of `net::forward`: the same bits.
                for ((a, w), &b) in acts
                    .chunks_exact_mut(BLOCK)
                    .zip(s.w1.chunks_exact(s.n_in))
                    .zip(s.b1)
                {
                    let x0 = self.x_col(0, r0);
                    a.iter_mut().zip(x0).for_each(|(a, x)| *a = w[0] * x);
                    for (i, &wi) in w.iter().enumerate().skip(1) {
                        let xi = self.x_col(i, r0);
                        a.iter_mut().zip(xi).for_each(|(a, x)| *a += wi * x);
                    }
                    a.iter_mut().for_each(|a| *a += b);
                    s.f1.apply_all(a);
                }
            }
            Net::Deep(params) => {
                let n = self.topology.n_neurons();
                for (r, a) in (r0..self.rows).zip(acts.chunks_exact_mut(n)) {
                    self.row_x(r, x);
                    net::forward(&self.topology, params, x, a);
                }
            }
        }
    }

    /// Outputs `y` and residuals `e` (zero past the last sample) of output `k` for the
    /// block at `r0`, from its activations.
    #[inline(always)]
    fn residuals(&self, net: &Net, r0: usize, acts: &[f64], k: usize, y: &mut Col, e: &mut Col) {
        match net {
            Net::Shallow(s) => {
                let w = &s.w2[k * s.n_hidden..(k + 1) * s.n_hidden];
                let a0 = col(acts, 0);
                y.iter_mut().zip(a0).for_each(|(y, a)| *y = w[0] * a);
                for (j, &wj) in w.iter().enumerate().skip(1) {
                    let aj = col(acts, j);
                    y.iter_mut().zip(aj).for_each(|(y, a)| *y += wj * a);
                }
                let b = s.b2[k];
                y.iter_mut().for_each(|y| *y += b);
                s.f2.apply_all(y);
            }
            Net::Deep(_) => {
                let n = self.topology.n_neurons();
                let at = n - self.topology.n_outputs() + k;
                for (y, a) in y.iter_mut().zip(acts.chunks_exact(n)) {
                    *y = a[at];
                }
            }
        }
        let valid = self.rows - r0;
        for (r, ((e, y), t)) in e.iter_mut().zip(&*y).zip(self.t_col(k, r0)).enumerate() {
            *e = if r < valid { t - y } else { 0.0 };
        }
    }

    /// Jacobian columns of output `k` for the block at `r0` into `cols` (zero past the last
    /// sample), given the block's activations and outputs.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn gradient_block(
        &self,
        net: &Net,
        r0: usize,
        acts: &[f64],
        k: usize,
        y: &Col,
        cols: &mut [f64],
        ws: &mut Scratch,
    ) {
        let valid = self.rows - r0;
        match net {
            Net::Shallow(s) => {
                let (n_in, h) = (s.n_in, s.n_hidden);
                let n_out = s.b2.len();
                let hidden_params = h * (n_in + 1);
                // Output layer: only output k's parameters move output k.
                let mut dk = [0.0; BLOCK];
                for (r, (d, &y)) in dk.iter_mut().zip(y).enumerate() {
                    *d = if r < valid {
                        s.f2.derivative_from_output(y)
                    } else {
                        0.0
                    };
                }
                for m in 0..n_out {
                    for j in 0..h {
                        let c = col_mut(cols, hidden_params + m * h + j);
                        if m == k {
                            let aj = col(acts, j);
                            c.iter_mut()
                                .zip(&dk)
                                .zip(aj)
                                .for_each(|((c, d), a)| *c = d * a);
                        } else {
                            c.fill(0.0);
                        }
                    }
                    let c = col_mut(cols, hidden_params + n_out * h + m);
                    if m == k {
                        c.copy_from_slice(&dk);
                    } else {
                        c.fill(0.0);
                    }
                }
                // Hidden layer: delta_j = f1'(a_j) w2[k][j] dk, then delta_j x_i and delta_j.
                for j in 0..h {
                    let wkj = s.w2[k * h + j];
                    let aj = col(acts, j);
                    let d = col_mut(cols, h * n_in + j);
                    for ((d, &g), &a) in d.iter_mut().zip(&dk).zip(aj) {
                        *d = g * wkj * s.f1.derivative_from_output(a);
                    }
                    let d = *col(cols, h * n_in + j);
                    for i in 0..n_in {
                        let xi = self.x_col(i, r0);
                        col_mut(cols, j * n_in + i)
                            .iter_mut()
                            .zip(&d)
                            .zip(xi)
                            .for_each(|((c, d), x)| *c = d * x);
                    }
                }
            }
            Net::Deep(params) => {
                let n = self.topology.n_neurons();
                for (r, a) in acts.chunks_exact(n).enumerate() {
                    if r < valid {
                        self.row_x(r0 + r, &mut ws.x);
                        net::output_gradient(
                            &self.topology,
                            params,
                            &ws.x,
                            a,
                            k,
                            &mut ws.delta,
                            &mut ws.row,
                        );
                    } else {
                        ws.row.fill(0.0);
                    }
                    for (i, &g) in ws.row.iter().enumerate() {
                        cols[i * BLOCK + r] = g;
                    }
                }
            }
        }
    }

    /// [`Self::chunk_sse_impl`] as [`kernels::level`] says: compiled for AVX2 with fused
    /// multiply-adds, for AVX2 unfused, or for the baseline. The two unfused copies give
    /// the same bits: Rust never fuses or reorders floating-point operations and the
    /// kernels fix the summation order, so only the vector width differs.
    fn chunk_sse(&self, net: &Net, c: usize, store: Option<&mut [f64]>, ws: &mut Workspace) -> f64 {
        struct ChunkSse<'a> {
            problem: &'a SeriesParallel,
            net: &'a Net<'a>,
            c: usize,
            store: Option<&'a mut [f64]>,
            ws: &'a mut Workspace,
        }
        impl Kernel for ChunkSse<'_> {
            type Output = f64;
            #[inline(always)]
            fn body<M: MulAdd>(self) -> f64 {
                (self.problem).chunk_sse_impl::<M>(self.net, self.c, self.store, self.ws)
            }
        }
        kernels::run(ChunkSse {
            problem: self,
            net,
            c,
            store,
            ws,
        })
    }

    /// [`Self::chunk_normal_impl`] compiled for `level` ([`kernels::level`] in training,
    /// each level in the tests), as [`Self::chunk_sse`].
    fn chunk_normal(
        &self,
        level: Level,
        net: &Net,
        c: usize,
        cached: Option<&[f64]>,
        ws: &mut Workspace,
    ) -> Vec<f64> {
        struct ChunkNormal<'a> {
            problem: &'a SeriesParallel,
            net: &'a Net<'a>,
            c: usize,
            cached: Option<&'a [f64]>,
            ws: &'a mut Workspace,
        }
        impl Kernel for ChunkNormal<'_> {
            type Output = Vec<f64>;
            #[inline(always)]
            fn body<M: MulAdd>(self) -> Vec<f64> {
                (self.problem).chunk_normal_impl::<M>(self.net, self.c, self.cached, self.ws)
            }
        }
        kernels::run_at(
            level,
            ChunkNormal {
                problem: self,
                net,
                c,
                cached,
                ws,
            },
        )
    }

    /// Sum of squared errors over chunk `c`. With `store`, the chunk's slice of the
    /// activation cache, the activations go there.
    #[inline(always)]
    fn chunk_sse_impl<M: MulAdd>(
        &self,
        net: &Net,
        c: usize,
        mut store: Option<&mut [f64]>,
        ws: &mut Workspace,
    ) -> f64 {
        let len = self.block_acts_len();
        let e = col_mut(&mut ws.cols, 0);
        let mut sse = [0.0; LANES];
        for (b, r0) in self.blocks(c).enumerate() {
            let acts = match store.as_deref_mut() {
                Some(s) => &mut s[b * len..(b + 1) * len],
                None => &mut ws.acts[..],
            };
            self.forward_block(net, r0, acts, &mut ws.scratch.x);
            for k in 0..self.topology.n_outputs() {
                self.residuals(net, r0, acts, k, &mut ws.y, e);
                add_lanes(&mut sse, dot_lanes::<M>(e, e));
            }
        }
        sum_lanes(sse)
    }

    /// Chunk `c`'s `[J e]^T [J e]`, upper triangle (`(n_params + 1)^2`, row-major): `J^T J`,
    /// then `J^T e` as the last column and the sum of squared errors in the corner. With
    /// `cached`, the chunk's slice of the activation cache, the forward pass is skipped.
    #[inline(always)]
    fn chunk_normal_impl<M: MulAdd>(
        &self,
        net: &Net,
        c: usize,
        cached: Option<&[f64]>,
        ws: &mut Workspace,
    ) -> Vec<f64> {
        let p = self.topology.n_params();
        let q = p + 1;
        let len = self.block_acts_len();
        let mut acc = vec![[0.0; LANES]; q * q];
        let Workspace {
            acts: own,
            cols,
            y,
            scratch,
        } = ws;
        for (b, r0) in self.blocks(c).enumerate() {
            let acts = match cached {
                Some(s) => &s[b * len..(b + 1) * len],
                None => {
                    self.forward_block(net, r0, own, &mut scratch.x);
                    &own[..]
                }
            };
            for k in 0..self.topology.n_outputs() {
                let (grad, e) = cols.split_at_mut(p * BLOCK);
                self.residuals(net, r0, acts, k, y, col_mut(e, 0));
                self.gradient_block(net, r0, acts, k, y, grad, scratch);
                add_gram_upper::<M>(cols, q, &mut acc);
            }
        }
        acc.into_iter().map(sum_lanes).collect()
    }
}

impl LeastSquares for SeriesParallel {
    fn n_params(&self) -> usize {
        self.topology.n_params()
    }

    fn n_residuals(&self) -> usize {
        self.rows * self.topology.n_outputs()
    }

    fn sse(&self, params: &[f64]) -> f64 {
        let net = self.net(params);
        let chunk_len = CHUNK_ROWS / BLOCK * self.block_acts_len();
        // A busy or poisoned cache only means no caching.
        let parts: Vec<f64> = match (&net, self.cache.try_lock()) {
            (Net::Shallow(_), Ok(mut cache)) => {
                let cache = &mut *cache;
                cache.params.clear();
                cache
                    .acts
                    .resize(self.padded / BLOCK * self.block_acts_len(), 0.0);
                let parts = cache
                    .acts
                    .par_chunks_mut(chunk_len)
                    .enumerate()
                    .map_init(
                        || self.workspace(),
                        |ws, (c, store)| self.chunk_sse(&net, c, Some(store), ws),
                    )
                    .collect();
                cache.params.extend_from_slice(params);
                parts
            }
            _ => (0..self.n_chunks())
                .into_par_iter()
                .map_init(
                    || self.workspace(),
                    |ws, c| self.chunk_sse(&net, c, None, ws),
                )
                .collect(),
        };
        // Reduced in chunk order, as in `normal_equations`: the same sums.
        parts.iter().fold(0.0, |a, b| a + b)
    }

    fn normal_equations(&self, params: &[f64], jtj: &mut [f64], jte: &mut [f64]) -> f64 {
        let p = self.n_params();
        let q = p + 1;
        let net = self.net(params);
        let chunk_len = CHUNK_ROWS / BLOCK * self.block_acts_len();
        let cache = self.cache.try_lock();
        let cached = cache
            .as_ref()
            .ok()
            .filter(|c| c.params == params)
            .map(|c| &c.acts[..]);
        let parts: Vec<Vec<f64>> = (0..self.n_chunks())
            .into_par_iter()
            .map_init(
                || self.workspace(),
                |ws, c| {
                    let cached = cached.map(|a| &a[c * chunk_len..]);
                    self.chunk_normal(kernels::level(), &net, c, cached, ws)
                },
            )
            .collect();
        // Reduced in chunk order: the same sums for any thread count.
        let mut sum = vec![0.0; q * q];
        for part in &parts {
            sum.iter_mut().zip(part).for_each(|(d, v)| *d += v);
        }
        for i in 0..p {
            for j in 0..p {
                jtj[i * p + j] = if j >= i {
                    sum[i * q + j]
                } else {
                    sum[j * q + i]
                };
            }
            jte[i] = sum[i * q + p];
        }
        sum[q * q - 1]
    }

    fn for_each_sample(&self, params: &mut [f64], visit: &mut SampleVisitor) -> Result<()> {
        let topo = &self.topology;
        let out_at = topo.n_neurons() - topo.n_outputs();
        let mut x = vec![0.0; topo.n_inputs()];
        let mut acts = vec![0.0; topo.n_neurons()];
        let mut delta = vec![0.0; topo.n_neurons()];
        let mut row = vec![0.0; topo.n_params()];
        for r in 0..self.rows {
            self.row_x(r, &mut x);
            for k in 0..topo.n_outputs() {
                net::forward(topo, params, &x, &mut acts);
                let e = self.t[k * self.padded + r] - acts[out_at + k];
                net::output_gradient(topo, params, &x, &acts, k, &mut delta, &mut row);
                visit(params, &row, e);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::narx::StructureKind;
    use crate::rng::seeded;
    use rand::RngExt;

    /// A narx-sp problem of two records with a partial last block, and parameters.
    fn problem(hidden: &[usize], acts: &[Activation], n_out: usize) -> (SeriesParallel, Vec<f64>) {
        let mut rng = seeded(3);
        let s = Structure::new(StructureKind::NarxSp, vec![0, 1], vec![1, 2], 1, n_out).unwrap();
        let topo = Topology::new(s.n_regressors(), hidden, n_out, acts).unwrap();
        let mut channel =
            |n: usize| -> Vec<f64> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
        let records: Vec<ScaledRecord> = [2500, 1700]
            .into_iter()
            .map(|n| (vec![channel(n)], (0..n_out).map(|_| channel(n)).collect()))
            .collect();
        let params = topo.init_params(&mut seeded(4));
        (SeriesParallel::new(&s, topo, &records).unwrap(), params)
    }

    fn all_chunks(p: &SeriesParallel, net: &Net, level: Level) -> Vec<Vec<f64>> {
        let mut ws = p.workspace();
        // Room for the deep path's activations, which a shallow topology does not make.
        ws.acts.resize(p.topology.n_neurons() * BLOCK, 0.0);
        (0..p.n_chunks())
            .map(|c| p.chunk_normal(level, net, c, None, &mut ws))
            .collect()
    }

    #[test]
    fn fused_kernel_gives_the_bits_of_the_per_sample_code() {
        use Activation::*;
        for (f1, f2) in [(Tanh, Linear), (Logsig, Tanh), (Linear, Logsig)] {
            for n_out in [1, 2] {
                let (p, params) = problem(&[3], &[f1, f2], n_out);
                let shallow = p.net(&params);
                assert!(matches!(shallow, Net::Shallow(_)));
                let deep = Net::Deep(&params);
                assert_eq!(
                    all_chunks(&p, &shallow, kernels::level()),
                    all_chunks(&p, &deep, kernels::level()),
                    "{f1:?}/{f2:?}, {n_out} outputs"
                );
            }
        }
    }

    #[test]
    fn vector_width_does_not_change_the_unfused_bits_and_fma_stays_close() {
        for hidden in [&[4][..], &[3, 2]] {
            let acts = vec![Activation::Tanh; hidden.len() + 1];
            let (p, params) = problem(hidden, &acts, 1);
            let net = p.net(&params);
            let baseline = all_chunks(&p, &net, Level::Baseline);
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                assert_eq!(all_chunks(&p, &net, Level::Avx2), baseline);
            }
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("fma") {
                for (f, b) in all_chunks(&p, &net, Level::Fma)
                    .iter()
                    .flatten()
                    .zip(baseline.iter().flatten())
                {
                    assert!((f - b).abs() <= 1e-12 * b.abs().max(1.0), "{f} vs {b}");
                }
            }
        }
    }

    #[test]
    fn cached_activations_give_the_same_normal_equations() {
        let (p, params) = problem(&[5], &[Activation::Tanh, Activation::Linear], 1);
        let n = p.n_params();
        let fresh = |p: &SeriesParallel| {
            let (mut jtj, mut jte) = (vec![0.0; n * n], vec![0.0; n]);
            let sse = p.normal_equations(&params, &mut jtj, &mut jte);
            (sse, jtj, jte)
        };
        let before = fresh(&p);
        let sse = p.sse(&params);
        assert_eq!(p.cache.lock().unwrap().params, params);
        assert_eq!(sse, before.0);
        assert_eq!(fresh(&p), before);
    }
}
