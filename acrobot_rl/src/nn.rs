//! A hand-written batched MLP: forward, backward, Adam, gradient-norm clipping, orthogonal init.
//!
//! Layers are `y = W x + b` with `W` stored `[out][in]` row-major (PyTorch's layout, so the
//! tensors are SB3's as they are) inside one flat parameter vector; hidden layers apply tanh.
//! For a batch X (B × in) the forward pass is `Y = X Wᵀ + b`; with upstream gradient G = ∂L/∂Y
//! the backward pass is `∂L/∂W += Gᵀ X`, `∂L/∂b += Σ_rows G`, `∂L/∂X = G W`, and through tanh
//! `∂L/∂z = ∂L/∂a ⊙ (1 − a²)`. Generic over f32 (training) and f64 (gradient checks against
//! finite differences).
//!
//! The three products of each layer go through one kernel, [`gemm_acc`]: `C += A B` with the left
//! factor read in place as row-major or transposed ([`AMat`]: `X` for `X Wᵀ`, `Gᵀ` for `Gᵀ X`, `G`
//! for `G W`), register tiles of 4 × 16 (AVX2, detected at run time) or 4 × 8, leftover rows in
//! 1–3-row tiles, narrow outputs (the 3- and 1-wide heads, the 6-wide input layer's `∂W`)
//! computed transposed; the forward's tanh is applied to each tile before it is stored
//! ([`gemm_acc_act`]). Every element of C gets its products added one k at a time, in k order,
//! with a separate multiply and add (no FMA), as the plain `for k { axpy }` loops did: the bits do
//! not depend on the tiling or the CPU's vector width (tests below compare bit patterns).
//! Single rows (the rollout with fewer than 4 envs) use per-output 8-lane dot products instead.
//!
//! Adam is PyTorch's: m ← β1 m + (1−β1) g, v ← β2 v + (1−β2) g²,
//! p ← p − (lr / (1 − β1ᵗ)) · m / (√v / √(1 − β2ᵗ) + ε). Gradient clipping is
//! `clip_grad_norm_`: g ← g · min(1, max_norm / (‖g‖₂ + 1e-6)).

use std::fmt::Debug;
use std::iter::Sum;
use std::ops::AddAssign;

use nalgebra::DMatrix;
use rand::Rng;
use rand_distr::StandardNormal;

/// The float types the network runs in.
pub trait Real: num_traits::Float + AddAssign + Send + Sync + Debug + Sum + Default + 'static {
    fn of(v: f64) -> Self {
        <Self as num_traits::NumCast>::from(v).expect("finite cast")
    }
    fn f64(self) -> f64 {
        num_traits::ToPrimitive::to_f64(&self).unwrap_or(f64::NAN)
    }
    /// The hidden-layer activation (exact `tanh` unless specialised).
    #[inline]
    fn act_tanh(self) -> Self {
        self.tanh()
    }
}
impl Real for f32 {
    /// Eigen's rational tanh approximation (`generic_fast_tanh_float`, a 13/6 odd/even
    /// polynomial ratio on [−7.905, 7.905]), a few float32 ulps from `tanhf` and
    /// vectorizable; the accuracy loss is below float32 training noise.
    #[inline]
    fn act_tanh(self) -> Self {
        fast_tanh_f32(self)
    }
}
impl Real for f64 {}

/// Eigen's `generic_fast_tanh_float` (its published constants, kept digit for digit).
#[inline]
#[allow(clippy::excessive_precision)]
pub fn fast_tanh_f32(x: f32) -> f32 {
    const A1: f32 = 4.893_524_558_917_86e-3;
    const A3: f32 = 6.372_619_288_754_36e-4;
    const A5: f32 = 1.485_722_357_179_79e-5;
    const A7: f32 = 5.122_297_090_371_14e-8;
    const A9: f32 = -8.604_671_522_137_35e-11;
    const A11: f32 = 2.000_187_904_824_77e-13;
    const A13: f32 = -2.760_768_477_423_55e-16;
    const B0: f32 = 4.893_525_185_543_85e-3;
    const B2: f32 = 2.268_434_632_439_00e-3;
    const B4: f32 = 1.185_347_056_866_54e-4;
    const B6: f32 = 1.198_258_394_667_02e-6;
    let xc = x.clamp(-7.905_311, 7.905_311);
    let x2 = xc * xc;
    let mut p = A13;
    p = p * x2 + A11;
    p = p * x2 + A9;
    p = p * x2 + A7;
    p = p * x2 + A5;
    p = p * x2 + A3;
    p = p * x2 + A1;
    p *= xc;
    let mut q = B6;
    q = q * x2 + B4;
    q = q * x2 + B2;
    q = q * x2 + B0;
    if x.abs() < 4e-4 {
        x
    } else {
        p / q
    }
}

/// One dense layer's place in the flat parameter vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layer {
    pub in_dim: usize,
    pub out_dim: usize,
    /// Offset of `W` (`out × in`), then `b` (`out`) follows at `b_off`.
    pub w_off: usize,
    pub b_off: usize,
}

impl Layer {
    pub fn n_params(&self) -> usize {
        self.in_dim * self.out_dim + self.out_dim
    }
}

/// Layers `sizes[0] → sizes[1] → …`, appended to a parameter count starting at `offset`.
pub fn layout(sizes: &[usize], offset: &mut usize) -> Vec<Layer> {
    sizes
        .windows(2)
        .map(|w| {
            let l = Layer { in_dim: w[0], out_dim: w[1], w_off: *offset, b_off: *offset + w[0] * w[1] };
            *offset += l.n_params();
            l
        })
        .collect()
}

#[inline]
pub fn dot<T: Real>(a: &[T], b: &[T]) -> T {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [T::zero(); 8];
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut s = (acc[0] + acc[4]) + (acc[1] + acc[5]) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (x, y) in ra.iter().zip(rb) {
        s += *x * *y;
    }
    s
}

#[inline]
pub fn axpy<T: Real>(alpha: T, x: &[T], y: &mut [T]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * *xi;
    }
}

/// Forward through `layers` (tanh on all but the last). `acts[0]` must hold the input
/// (B × in); `acts[k + 1]` receives layer k's output (post-tanh for hidden layers).
pub fn forward<T: Real>(params: &[T], layers: &[Layer], batch: usize, acts: &mut [Vec<T>]) {
    forward_with(params, layers, None, batch, acts);
}

/// Each layer's `Wᵀ` (`in × out`), what the batched forward multiplies by: computed once and
/// handed to [`forward_with`] while the parameters do not change (a whole rollout).
pub fn transposed_weights<T: Real>(params: &[T], layers: &[Layer]) -> Vec<Vec<T>> {
    let mut out = vec![Vec::new(); layers.len()];
    transpose_layers_into(params, 0, layers, &mut out);
    out
}

/// [`transposed_weights`] into reused buffers, from a slice of the parameters that starts at
/// parameter offset `base` (so half of a parameter vector can be handled on its own).
pub fn transpose_layers_into<T: Real>(params: &[T], base: usize, layers: &[Layer], out: &mut [Vec<T>]) {
    for (l, t) in layers.iter().zip(out.iter_mut()) {
        let w = &params[l.w_off - base..l.w_off - base + l.in_dim * l.out_dim];
        t.resize(l.in_dim * l.out_dim, T::zero());
        transpose_into(w, l.out_dim, l.in_dim, t);
    }
}

/// [`forward`] with the layers' `Wᵀ` precomputed by [`transposed_weights`] from the same `params`
/// (`None`: transposed here, per call). The same bits either way.
pub fn forward_with<T: Real>(params: &[T], layers: &[Layer], wt: Option<&[Vec<T>]>, batch: usize, acts: &mut [Vec<T>]) {
    let n = layers.len();
    for (k, l) in layers.iter().enumerate() {
        let (lo, hi) = acts.split_at_mut(k + 1);
        let x = &lo[k];
        let y = &mut hi[0];
        y.resize(batch * l.out_dim, T::zero());
        let w = &params[l.w_off..l.w_off + l.in_dim * l.out_dim];
        let b = &params[l.b_off..l.b_off + l.out_dim];
        if batch >= 4 {
            // Y = 1 bᵀ + X Wᵀ with Wᵀ (in × out): per output element the same sequence
            // y ← b; y ← y + x_i · w_i (i = 0, 1, …) as row-by-row axpy updates, register-blocked.
            let own;
            let t: &[T] = match wt {
                Some(wt) => &wt[k],
                None => {
                    own = transpose(w, l.out_dim, l.in_dim);
                    &own
                }
            };
            for r in 0..batch {
                y[r * l.out_dim..(r + 1) * l.out_dim].copy_from_slice(b);
            }
            gemm_acc_act(y, batch, l.out_dim, l.in_dim, AMat::Rows(x, l.in_dim), t, k + 1 < n);
            continue;
        }
        // Single rows (rollout steps with few envs): per-output dot products.
        for r in 0..batch {
            let xr = &x[r * l.in_dim..(r + 1) * l.in_dim];
            let yr = &mut y[r * l.out_dim..(r + 1) * l.out_dim];
            for o in 0..l.out_dim {
                yr[o] = b[o] + dot(xr, &w[o * l.in_dim..(o + 1) * l.in_dim]);
            }
            if k + 1 < n {
                for v in yr.iter_mut() {
                    *v = v.act_tanh();
                }
            }
        }
    }
}

/// `rows × cols` row-major `w` → its `cols × rows` transpose, 8 source rows at a time (contiguous
/// 8-wide writes, 8 sequential read streams).
fn transpose<T: Real>(w: &[T], rows: usize, cols: usize) -> Vec<T> {
    let mut t = vec![T::zero(); rows * cols];
    transpose_into(w, rows, cols, &mut t);
    t
}

fn transpose_into<T: Real>(w: &[T], rows: usize, cols: usize, t: &mut [T]) {
    let r8 = rows - rows % 8;
    for o0 in (0..r8).step_by(8) {
        let src: [&[T]; 8] = std::array::from_fn(|j| &w[(o0 + j) * cols..(o0 + j + 1) * cols]);
        for (i, dst) in t.chunks_exact_mut(rows).enumerate() {
            let d = &mut dst[o0..o0 + 8];
            for j in 0..8 {
                d[j] = src[j][i];
            }
        }
    }
    for o in r8..rows {
        for i in 0..cols {
            t[i * rows + o] = w[o * cols + i];
        }
    }
}

/// The left factor of [`gemm_acc`], read in place: `Rows(a, lda)` is `A[m][k] = a[m·lda + k]`
/// (row-major, e.g. a batch of inputs), `Cols(a, lda)` is `A[m][k] = a[k·lda + m]` (A stored
/// transposed, e.g. `Gᵀ` for `∂W += Gᵀ X` with G row-major).
#[derive(Clone, Copy, Debug)]
pub enum AMat<'a, T> {
    Rows(&'a [T], usize),
    Cols(&'a [T], usize),
}

impl<T: Real> AMat<'_, T> {
    #[inline(always)]
    fn at(&self, m: usize, k: usize) -> T {
        match *self {
            AMat::Rows(a, lda) => a[m * lda + k],
            AMat::Cols(a, lda) => a[k * lda + m],
        }
    }
}

/// `C += A B` accumulation `C[m][n] += Σ_k A[m][k] · B[k][n]` (C: `rows × cols`,
/// B: `depth × cols`, both row-major; A as [`AMat`]), summed **sequentially in k** with separate
/// multiply and add, exactly as `for k { axpy(A[m][k], B[k], C[m]) }` does — so the result is
/// bit-identical to the plain axpy loops — but in MR × NR register tiles, so C is loaded and stored
/// once per tile instead of once per k, and each B chunk once per MR rows. On x86-64 CPUs with AVX2
/// (checked at run time) the tiles are 4 × 16 in 256-bit registers, else 4 × 8; the lane width
/// changes only how many independent elements are computed at once, never the order of any
/// element's sum. No FMA: a fused multiply-add rounds once instead of twice and would change bits.
#[inline]
pub fn gemm_acc<T: Real>(c: &mut [T], rows: usize, cols: usize, depth: usize, a: AMat<'_, T>, bm: &[T]) {
    gemm_acc_act(c, rows, cols, depth, a, bm, false);
}

/// [`gemm_acc`], then (`tanh`) `C ← act_tanh(C)`, applied to each register tile before it is
/// stored (the divisions of the rational tanh overlap the next tile's multiply-adds); the same
/// bits as `gemm_acc` followed by a separate tanh pass.
#[inline]
pub fn gemm_acc_act<T: Real>(
    c: &mut [T],
    rows: usize,
    cols: usize,
    depth: usize,
    a: AMat<'_, T>,
    bm: &[T],
    tanh: bool,
) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (detected just above).
            unsafe { gemm_acc_avx2(c, (rows, cols, depth), a, bm, tanh) };
            return;
        }
    }
    gemm_tiles::<T, 4, 8>(c, (rows, cols, depth), a, bm, tanh);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn gemm_acc_avx2<T: Real>(c: &mut [T], dims: (usize, usize, usize), a: AMat<'_, T>, bm: &[T], tanh: bool) {
    gemm_tiles::<T, 4, 16>(c, dims, a, bm, tanh);
}

#[inline(always)]
fn gemm_tiles<T: Real, const MR: usize, const NR: usize>(
    c: &mut [T],
    (rows, cols, depth): (usize, usize, usize),
    a: AMat<'_, T>,
    bm: &[T],
    tanh: bool,
) {
    assert!(c.len() >= rows * cols && bm.len() >= depth * cols, "gemm_acc: buffers too small");
    match a {
        AMat::Rows(av, lda) => assert!(rows == 0 || depth == 0 || av.len() >= (rows - 1) * lda + depth),
        AMat::Cols(av, lda) => assert!(rows == 0 || depth == 0 || av.len() >= (depth - 1) * lda + rows),
    }
    if cols < NR && rows >= NR {
        // Narrow C (the 3- or 1-wide heads, the 6-wide first-layer dW): accumulate Cᵀ instead,
        // Cᵀ[n][m] += Σ_k Bᵀ[n][k] · Aᵀ[k][m], so the long side is the vector side; each element
        // still gets the same products added in the same k order. Bᵀ is B read column-wise
        // (`Cols(bm, cols)`); Aᵀ is A itself when A is stored transposed, else a transposed copy.
        let copy;
        let at: &[T] = match a {
            AMat::Cols(av, lda) if lda == rows => &av[..depth * rows],
            AMat::Rows(av, lda) if lda == depth => {
                copy = transpose(&av[..rows * depth], rows, depth);
                &copy
            }
            _ => {
                let mut t = vec![T::zero(); depth * rows];
                for (kk, tr) in t.chunks_exact_mut(rows).enumerate() {
                    for (m, v) in tr.iter_mut().enumerate() {
                        *v = a.at(m, kk);
                    }
                }
                copy = t;
                &copy
            }
        };
        let mut ct = vec![T::zero(); cols * rows];
        for m in 0..rows {
            for n in 0..cols {
                ct[n * rows + m] = c[m * cols + n];
            }
        }
        tiles_core::<T, MR, NR>(&mut ct, (cols, rows, depth), AMat::Cols(bm, cols), at, tanh);
        for m in 0..rows {
            for n in 0..cols {
                c[m * cols + n] = ct[n * rows + m];
            }
        }
        return;
    }
    tiles_core::<T, MR, NR>(c, (rows, cols, depth), a, bm, tanh);
}

/// One MR × NR tile of C at (m0, n0): load, `depth` rank-1 updates in k order, store.
#[inline(always)]
fn tile<T: Real, const MR: usize, const NR: usize>(
    c: &mut [T],
    (cols, depth): (usize, usize),
    (m0, n0): (usize, usize),
    a: AMat<'_, T>,
    brows: &[T],
    tanh: bool,
) {
    let mut acc = [[T::zero(); NR]; MR];
    for (ri, row) in acc.iter_mut().enumerate() {
        row.copy_from_slice(&c[(m0 + ri) * cols + n0..(m0 + ri) * cols + n0 + NR]);
    }
    match a {
        AMat::Cols(av, lda) => {
            // the MR values of A for one k are contiguous: one bounds check per k for each operand
            for (arow, brow) in av.chunks(lda).zip(brows.chunks_exact(cols)).take(depth) {
                let ak: &[T; MR] = arow[m0..m0 + MR].try_into().expect("MR-wide chunk");
                let bk: &[T; NR] = brow[n0..n0 + NR].try_into().expect("NR-wide chunk");
                for (row, &x) in acc.iter_mut().zip(ak) {
                    for j in 0..NR {
                        row[j] += x * bk[j];
                    }
                }
            }
        }
        AMat::Rows(av, lda) => {
            // MR row streams of A, each exactly `depth` long (so `ar[ri][kk]` needs no check)
            let ar: [&[T]; MR] = std::array::from_fn(|ri| &av[(m0 + ri) * lda..(m0 + ri) * lda + depth]);
            for (kk, brow) in brows.chunks_exact(cols).take(depth).enumerate() {
                let bk: &[T; NR] = brow[n0..n0 + NR].try_into().expect("NR-wide chunk");
                for (row, r) in acc.iter_mut().zip(&ar) {
                    let x = r[kk];
                    for j in 0..NR {
                        row[j] += x * bk[j];
                    }
                }
            }
        }
    }
    if tanh {
        for row in acc.iter_mut() {
            for v in row.iter_mut() {
                *v = v.act_tanh();
            }
        }
    }
    for (ri, row) in acc.iter().enumerate() {
        c[(m0 + ri) * cols + n0..(m0 + ri) * cols + n0 + NR].copy_from_slice(row);
    }
}

#[inline(always)]
fn tiles_core<T: Real, const MR: usize, const NR: usize>(
    c: &mut [T],
    (rows, cols, depth): (usize, usize, usize),
    a: AMat<'_, T>,
    bm: &[T],
    tanh: bool,
) {
    if depth == 0 {
        if tanh {
            c[..rows * cols].iter_mut().for_each(|v| *v = v.act_tanh());
        }
        return;
    }
    let (m_full, n_full) = (rows - rows % MR, cols - cols % NR);
    {
        let brows = &bm[..depth * cols];
        for n0 in (0..n_full).step_by(NR) {
            for m0 in (0..m_full).step_by(MR) {
                tile::<T, MR, NR>(c, (cols, depth), (m0, n0), a, brows, tanh);
            }
            // the last rows % MR rows in shorter tiles (the 3-row dW of a 3-way head, say)
            let m = m_full;
            match rows - m {
                0 => {}
                1 => tile::<T, 1, NR>(c, (cols, depth), (m, n0), a, brows, tanh),
                2 => tile::<T, 2, NR>(c, (cols, depth), (m, n0), a, brows, tanh),
                3 => tile::<T, 3, NR>(c, (cols, depth), (m, n0), a, brows, tanh),
                r => {
                    for mm in m..m + r {
                        tile::<T, 1, NR>(c, (cols, depth), (mm, n0), a, brows, tanh);
                    }
                }
            }
        }
    }
    // remainder columns n_full.. of every row, same k order
    if n_full < cols {
        for m in 0..rows {
            let cm = &mut c[m * cols + n_full..(m + 1) * cols];
            for kk in 0..depth {
                axpy(a.at(m, kk), &bm[kk * cols + n_full..(kk + 1) * cols], cm);
            }
            if tanh {
                cm.iter_mut().for_each(|v| *v = v.act_tanh());
            }
        }
    }
}

/// Backward: `dout` (B × out of the last layer) is ∂L/∂(last output); accumulates parameter
/// gradients into `grads`. `scratch` is reused between calls.
pub fn backward<T: Real>(
    params: &[T],
    grads: &mut [T],
    layers: &[Layer],
    batch: usize,
    acts: &[Vec<T>],
    dout: &[T],
    scratch: &mut (Vec<T>, Vec<T>),
) {
    let (g, gx) = scratch;
    g.clear();
    g.extend_from_slice(&dout[..batch * layers.last().map_or(0, |l| l.out_dim)]);
    for k in (0..layers.len()).rev() {
        let l = layers[k];
        let x = &acts[k];
        {
            let (gw, gb) = grads[l.w_off..l.b_off + l.out_dim].split_at_mut(l.in_dim * l.out_dim);
            // ∂L/∂b += Σ_rows G (row order), ∂L/∂W += Gᵀ X (row order, register-blocked)
            for r in 0..batch {
                for (gbo, go) in gb.iter_mut().zip(&g[r * l.out_dim..(r + 1) * l.out_dim]) {
                    *gbo += *go;
                }
            }
            gemm_acc(gw, l.out_dim, l.in_dim, batch, AMat::Cols(g, l.out_dim), x);
        }
        if k == 0 {
            break;
        }
        let w = &params[l.w_off..l.w_off + l.in_dim * l.out_dim];
        gx.clear();
        gx.resize(batch * l.in_dim, T::zero());
        // ∂L/∂X = G W, then through the tanh that produced acts[k]
        gemm_acc(gx, batch, l.in_dim, l.out_dim, AMat::Rows(g, l.out_dim), w);
        for (gv, a) in gx.iter_mut().zip(x.iter()) {
            *gv = *gv * (T::one() - *a * *a);
        }
        std::mem::swap(g, gx);
    }
}

/// `torch.nn.init.orthogonal_(W, gain)` semantics (QR of a Gaussian matrix, sign-fixed by
/// diag(R)), for a `rows × cols` weight, written row-major into `out`; uses our RNG.
pub fn orthogonal<T: Real, R: Rng>(rng: &mut R, rows: usize, cols: usize, gain: f64, out: &mut [T]) {
    let (r, c) = if rows < cols { (cols, rows) } else { (rows, cols) };
    let m = DMatrix::<f64>::from_fn(r, c, |_, _| rng.sample::<f64, _>(StandardNormal));
    let qr = m.qr();
    let mut q = qr.q();
    let rr = qr.r();
    for j in 0..c {
        let s = if rr[(j, j)] < 0.0 { -1.0 } else { 1.0 };
        for i in 0..r {
            q[(i, j)] *= s;
        }
    }
    for i in 0..rows {
        for j in 0..cols {
            let v = if rows < cols { q[(j, i)] } else { q[(i, j)] };
            out[i * cols + j] = T::of(gain * v);
        }
    }
}

/// PyTorch's Adam.
#[derive(Clone, Debug)]
pub struct Adam<T> {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    pub t: u64,
    m: Vec<T>,
    v: Vec<T>,
}

impl<T: Real> Adam<T> {
    pub fn new(n: usize, lr: f64, eps: f64) -> Self {
        Self { lr, beta1: 0.9, beta2: 0.999, eps, t: 0, m: vec![T::zero(); n], v: vec![T::zero(); n] }
    }
    pub fn step(&mut self, params: &mut [T], grads: &[T]) {
        let k = self.advance();
        let n = params.len();
        adam_dispatch(&k, params, &grads[..n], &mut self.m[..n], &mut self.v[..n]);
    }

    /// [`Adam::step`] as two halves split at parameter `split`, joined on rayon's pool, each half
    /// followed by `lo_then(updated params[..split])` / `hi_then(updated params[split..])` on the
    /// same thread. Elementwise, so the same bits as `step` for any split and thread count.
    pub fn step_split(
        &mut self,
        params: &mut [T],
        grads: &[T],
        split: usize,
        lo_then: impl FnOnce(&[T]) + Send,
        hi_then: impl FnOnce(&[T]) + Send,
    ) {
        let k = self.advance();
        let n = params.len();
        let split = split.min(n);
        let (pl, ph) = params.split_at_mut(split);
        let (gl, gh) = grads[..n].split_at(split);
        let (ml, mh) = self.m[..n].split_at_mut(split);
        let (vl, vh) = self.v[..n].split_at_mut(split);
        rayon::join(
            || {
                adam_dispatch(&k, pl, gl, ml, vl);
                lo_then(pl)
            },
            || {
                adam_dispatch(&k, ph, gh, mh, vh);
                hi_then(ph)
            },
        );
    }

    /// t ← t + 1 and this step's constants.
    fn advance(&mut self) -> AdamK<T> {
        self.t += 1;
        let bc1 = 1.0 - self.beta1.powi(self.t as i32);
        let bc2 = 1.0 - self.beta2.powi(self.t as i32);
        let (b1, b2) = (T::of(self.beta1), T::of(self.beta2));
        AdamK {
            b1,
            b2,
            ob1: T::one() - b1,
            ob2: T::one() - b2,
            sbc2: T::of(bc2.sqrt()),
            eps: T::of(self.eps),
            step: T::of(self.lr / bc1),
        }
    }
}

fn adam_dispatch<T: Real>(k: &AdamK<T>, params: &mut [T], grads: &[T], m: &mut [T], v: &mut [T]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (detected just above).
            unsafe { adam_avx2(k, params, grads, m, v) };
            return;
        }
    }
    adam_kernel(k, params, grads, m, v);
}

/// Adam's per-step constants (in T).
struct AdamK<T> {
    b1: T,
    b2: T,
    ob1: T,
    ob2: T,
    sbc2: T,
    eps: T,
    step: T,
}

/// The elementwise Adam update on zipped slices (no bounds checks, so it vectorizes); per element
/// the same IEEE operations in the same order as the formula in the module doc.
#[inline(always)]
fn adam_kernel<T: Real>(k: &AdamK<T>, params: &mut [T], grads: &[T], m: &mut [T], v: &mut [T]) {
    for (((p, &g), m), v) in params.iter_mut().zip(grads).zip(m).zip(v) {
        *m = k.b1 * *m + k.ob1 * g;
        *v = k.b2 * *v + k.ob2 * g * g;
        let denom = v.sqrt() / k.sbc2 + k.eps;
        *p = *p - k.step * *m / denom;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn adam_avx2<T: Real>(k: &AdamK<T>, params: &mut [T], grads: &[T], m: &mut [T], v: &mut [T]) {
    adam_kernel(k, params, grads, m, v);
}

/// `g ← g + h` elementwise, returning ‖g + h‖₂ with the squares summed in f64 in index order —
/// the norm [`clip_grad_norm`] computes, fused into the pass that joins two partial gradients.
pub fn add_assign_norm<T: Real>(g: &mut [T], h: &[T]) -> f64 {
    let mut s = 0f64;
    for (a, &b) in g.iter_mut().zip(h) {
        *a += b;
        s += a.f64() * a.f64();
    }
    s.sqrt()
}

/// The scaling of [`clip_grad_norm`] for a gradient whose norm is already known.
pub fn clip_to_norm<T: Real>(grads: &mut [T], norm: f64, max_norm: f64) {
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        let c = T::of(coef);
        grads.iter_mut().for_each(|g| *g = *g * c);
    }
}

/// `clip_grad_norm_(max_norm)`; returns the norm before clipping.
pub fn clip_grad_norm<T: Real>(grads: &mut [T], max_norm: f64) -> f64 {
    let norm = grads.iter().map(|g| g.f64() * g.f64()).sum::<f64>().sqrt();
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        let c = T::of(coef);
        grads.iter_mut().for_each(|g| *g = *g * c);
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn batched_and_single_row_forward_agree() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
        let mut off = 0;
        let layers = layout(&[6, 64, 64, 3], &mut off);
        let p: Vec<f64> = (0..off).map(|_| rng.sample::<f64, _>(StandardNormal) * 0.2).collect();
        let b = 8;
        let x: Vec<f64> = (0..b * 6).map(|_| rng.sample::<f64, _>(StandardNormal)).collect();
        let mut acts = vec![x.clone(), vec![], vec![], vec![]];
        forward(&p, &layers, b, &mut acts);
        for r in 0..b {
            let mut one = vec![x[r * 6..(r + 1) * 6].to_vec(), vec![], vec![], vec![]];
            forward(&p, &layers, 1, &mut one);
            for k in 0..3 {
                assert!((one[3][k] - acts[3][r * 3 + k]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn gemm_acc_is_bit_identical_to_axpy_loops() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        for (rows, cols, depth) in [
            (32, 64, 64),
            (33, 6, 64),
            (3, 64, 32),
            (64, 1, 64),
            (32, 3, 64),
            (64, 6, 32),
            (17, 5, 9),
            (5, 13, 7),
            (1, 3, 1),
            (4, 8, 0),
        ] {
            let a: Vec<f32> = (0..rows * depth).map(|_| rng.sample::<f32, _>(StandardNormal)).collect();
            let bm: Vec<f32> = (0..depth * cols).map(|_| rng.sample::<f32, _>(StandardNormal)).collect();
            let c0: Vec<f32> = (0..rows * cols).map(|_| rng.sample::<f32, _>(StandardNormal)).collect();
            let mut naive = c0.clone();
            for m in 0..rows {
                for k in 0..depth {
                    axpy(a[m * depth + k], &bm[k * cols..(k + 1) * cols], &mut naive[m * cols..(m + 1) * cols]);
                }
            }
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            // A row-major, and the same A stored transposed (with a padded leading dimension)
            let lda = rows + 2;
            let mut at = vec![f32::NAN; depth * lda];
            for m in 0..rows {
                for k in 0..depth {
                    at[k * lda + m] = a[m * depth + k];
                }
            }
            for am in [AMat::Rows(&a[..], depth), AMat::Cols(&at[..], lda)] {
                let mut c = c0.clone();
                gemm_acc(&mut c, rows, cols, depth, am, &bm);
                assert_eq!(bits(&c), bits(&naive), "{rows}x{cols}x{depth} {am:?}");
                // the portable 4 x 8 tiling too (the dispatcher picks 4 x 16 on AVX2 machines)
                let mut c8 = c0.clone();
                gemm_tiles::<f32, 4, 8>(&mut c8, (rows, cols, depth), am, &bm, false);
                assert_eq!(bits(&c8), bits(&naive), "4x8 {rows}x{cols}x{depth}");
            }
        }
    }

    #[test]
    fn fused_tanh_matches_gemm_then_scalar_tanh_bits() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(13);
        for (rows, cols, depth) in
            [(32, 64, 64), (32, 64, 6), (8, 64, 64), (33, 6, 64), (7, 19, 5), (32, 3, 64), (4, 8, 0)]
        {
            let a: Vec<f32> = (0..rows * depth).map(|_| rng.sample::<f32, _>(StandardNormal)).collect();
            let bm: Vec<f32> = (0..depth * cols).map(|_| rng.sample::<f32, _>(StandardNormal)).collect();
            let mut c0: Vec<f32> = (0..rows * cols).map(|_| rng.sample::<f32, _>(StandardNormal)).collect();
            c0[0] = 1e-5; // the small-|x| branch of the rational tanh
            let mut want = c0.clone();
            gemm_acc(&mut want, rows, cols, depth, AMat::Rows(&a, depth), &bm);
            want.iter_mut().for_each(|v| *v = fast_tanh_f32(*v));
            let mut got = c0.clone();
            gemm_acc_act(&mut got, rows, cols, depth, AMat::Rows(&a, depth), &bm, true);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&want), "{rows}x{cols}x{depth}");
        }
    }

    #[test]
    fn transpose_is_exact() {
        for (r, c) in [(64, 64), (64, 6), (3, 64), (13, 5), (1, 1)] {
            let w: Vec<f32> = (0..r * c).map(|i| i as f32 * 0.5 - 3.0).collect();
            let t = transpose(&w, r, c);
            for o in 0..r {
                for i in 0..c {
                    assert_eq!(t[i * r + o].to_bits(), w[o * c + i].to_bits());
                }
            }
        }
    }

    #[test]
    fn fast_tanh_is_close() {
        let mut worst = 0f64;
        for i in -200_000..=200_000 {
            let x = i as f32 * 1e-4;
            worst = worst.max((fast_tanh_f32(x) as f64 - (x as f64).tanh()).abs());
        }
        assert!(worst < 5e-7, "max error {worst}");
    }

    #[test]
    fn orthogonal_is_orthogonal() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        for (r, c) in [(64, 6), (3, 64), (64, 64)] {
            let mut w = vec![0f64; r * c];
            orthogonal(&mut rng, r, c, 2f64.sqrt(), &mut w);
            let m = DMatrix::from_row_slice(r, c, &w);
            let g = if r >= c { m.transpose() * &m } else { &m * m.transpose() };
            let k = r.min(c);
            assert!((g - DMatrix::identity(k, k) * 2.0).abs().max() < 1e-10);
        }
    }

    #[test]
    fn mlp_gradient_matches_finite_differences() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let mut off = 0;
        let layers = layout(&[5, 7, 6, 3], &mut off);
        let mut p: Vec<f64> = (0..off).map(|_| rng.sample::<f64, _>(StandardNormal) * 0.5).collect();
        let b = 4;
        let x: Vec<f64> = (0..b * 5).map(|_| rng.sample::<f64, _>(StandardNormal)).collect();
        let wout: Vec<f64> = (0..b * 3).map(|_| rng.sample::<f64, _>(StandardNormal)).collect();
        let loss = |p: &[f64]| {
            let mut acts = vec![x.clone(), vec![], vec![], vec![]];
            forward(p, &layers, b, &mut acts);
            acts[3].iter().zip(&wout).map(|(y, w)| y * w + 0.5 * y * y).sum::<f64>()
        };
        let mut acts = vec![x.clone(), vec![], vec![], vec![]];
        forward(&p, &layers, b, &mut acts);
        let dout: Vec<f64> = acts[3].iter().zip(&wout).map(|(y, w)| w + y).collect();
        let mut g = vec![0.0; off];
        backward(&p, &mut g, &layers, b, &acts, &dout, &mut (vec![], vec![]));
        for i in 0..off {
            let h = 1e-6;
            let old = p[i];
            p[i] = old + h;
            let lp = loss(&p);
            p[i] = old - h;
            let lm = loss(&p);
            p[i] = old;
            let fd = (lp - lm) / (2.0 * h);
            assert!((fd - g[i]).abs() < 1e-6 * (1.0 + fd.abs()), "param {i}: fd {fd} vs {}", g[i]);
        }
    }
}
