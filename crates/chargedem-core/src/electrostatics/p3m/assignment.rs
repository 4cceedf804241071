//! Charge assignment with centred cardinal B-splines of order p (Hockney–Eastwood W_p).
//!
//! W_p(x) = M_p(x + p/2), where M_1 = 1 on [0, 1) and
//! M_n(x) = [x M_{n−1}(x) + (n − x) M_{n−1}(x − 1)]/(n − 1) (support [0, n)).
//! A charge at mesh coordinate u (fractional coordinate × mesh size) covers the p points
//! j = j0 … j0+p−1 with j0 = ⌈u − p/2⌉ and weights W_p(j − u) = M_p(t + k), t = j0 − u + p/2.
//! The weights sum to one. Fourier transform: Ŵ(k) = [sinc(kh/2)]^p.
//!
//! Interpolation of the mesh field back to a charge uses the same weights,
//! F_i = q_i Σ_j W_p(r_i − r_j) E_j, so that assignment and interpolation are computed once
//! per charge ([`Stencil`]) and monomorphised per order (the loops unroll).
//!
//! Charges are visited in mesh-row order ([`mesh_order`]: by the z, y mesh row of their
//! position, a counting sort), so that consecutive stencils share cache lines of the mesh;
//! in id order each of the p² rows a stencil touches is a cache miss. The assignment and the
//! interpolation read their per-charge inputs (mesh coordinates, charges) and write their
//! forces in that visiting order ([`gather_visits`], [`scatter_visits`]): a mesh row holds
//! charges from anywhere in the particle arrays, and one cache miss per charge inside the
//! stencil loops cost as much as the stencil arithmetic once 10⁵ charges left L2.
//!
//! Reference: R. W. Hockney, J. W. Eastwood, Computer Simulation Using Particles (1988);
//! M. Deserno, C. Holm, J. Chem. Phys. 109, 7678 (1998). Order p = 1 … 7.

use super::real::MeshReal;

/// Largest supported assignment order.
pub const MAX_ORDER: usize = 7;

/// Fills `w[..p]` with the order-`p` weights for mesh coordinate `u` (dimensionless) and
/// returns the first mesh index j0 (not wrapped).
#[inline]
pub fn bspline_weights(p: usize, u: f64, w: &mut [f64; MAX_ORDER]) -> i64 {
    match p {
        1 => bspline_weights_n::<1>(u, w),
        2 => bspline_weights_n::<2>(u, w),
        3 => bspline_weights_n::<3>(u, w),
        4 => bspline_weights_n::<4>(u, w),
        5 => bspline_weights_n::<5>(u, w),
        6 => bspline_weights_n::<6>(u, w),
        7 => bspline_weights_n::<7>(u, w),
        _ => panic!("assignment order must be 1..={MAX_ORDER}, got {p}"),
    }
}

/// 1/k for k = 1..MAX_ORDER (index 0 unused), evaluated at compile time.
const RECIPROCALS: [f64; MAX_ORDER + 1] = [0.0, 1.0, 1.0 / 2.0, 1.0 / 3.0, 1.0 / 4.0, 1.0 / 5.0, 1.0 / 6.0, 1.0 / 7.0];

/// [`bspline_weights`] for a compile-time order `P`: the recursion unrolls and the
/// reciprocals 1/(n−1) fold to constants (same operations, hence the same bits).
#[inline(always)]
pub fn bspline_weights_n<const P: usize>(u: f64, w: &mut [f64; MAX_ORDER]) -> i64 {
    let p = P;
    let half = 0.5 * p as f64;
    let j0 = (u - half).ceil();
    let t = j0 - u + half; // in [0, 1)
    w[0] = 1.0;
    for k in 1..p {
        w[k] = 0.0;
    }
    for n in 2..=p {
        // A table, not 1.0 / (n − 1): the loops are not always unrolled, and a division per
        // level sat on the critical path (same correctly rounded values, same bits).
        let inv = RECIPROCALS[n - 1];
        let nf = n as f64;
        for k in (1..n).rev() {
            let x = t + k as f64;
            w[k] = (x * w[k] + (nf - x) * w[k - 1]) * inv;
        }
        w[0] = t * w[0] * inv;
    }
    j0 as i64
}

/// Order-4 (cubic) weights in closed form, as [`bspline_weights_n::<4>`] up to rounding:
/// with t = j0 − u + 2 ∈ [0, 1), W = (t³, −3t³ + 3t² + 3t + 1, 3t³ − 6t² + 4, (1 − t)³)/6.
/// Independent operations instead of the recursion's chain: the per-step mean field of the
/// Coulomb term evaluates these for every charge.
#[inline(always)]
pub fn cubic_weights(u: f64) -> ([f64; 4], i64) {
    let j0 = (u - 2.0).ceil();
    let t = j0 - u + 2.0;
    let (t2, s) = (t * t, 1.0 - t);
    let t3 = t2 * t;
    const SIXTH: f64 = 1.0 / 6.0;
    ([t3 * SIXTH, (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) * SIXTH, (3.0 * t3 - 6.0 * t2 + 4.0) * SIXTH, s * s * s * SIXTH], j0 as i64)
}

/// Scratch of [`assign`]: per charge (in visiting order) the offset t along one axis, and
/// the weights by level, \[k\]\[charge\].
#[derive(Clone, Debug, Default)]
pub struct WeightScratch {
    t: Vec<f64>,
    w: Vec<f64>,
    dw: Vec<f64>,
}

/// The order-`P` weights of many charges at once: [`bspline_weights_n`] with the loop over
/// charges innermost, so that each level of the recursion vectorises across charges. Per
/// charge the operations and their order are those of [`bspline_weights_n`] (same bits).
/// `t` are the offsets t = j0 − u + P/2 ∈ [0, 1); `w` (\[k\]\[charge\], length P·n) receives
/// the weights.
pub fn bspline_weights_many<const P: usize>(t: &[f64], w: &mut [f64]) {
    bspline_weights_and_derivatives::<P>(t, w, None);
}

/// [`bspline_weights_many`], and if `dw` is given (length P·n, \[k\]\[charge\]) the derivatives
/// ∂W_p(j − u)/∂u of the weights with respect to the mesh coordinate u:
/// dW_k = M_{p−1}(t + k − 1) − M_{p−1}(t + k) (from M_p′(x) = M_{p−1}(x) − M_{p−1}(x − 1)
/// and ∂t/∂u = −1), taken from the order-(p − 1) level of the recursion. They sum to zero.
pub fn bspline_weights_and_derivatives<const P: usize>(t: &[f64], w: &mut [f64], mut dw: Option<&mut [f64]>) {
    let n = t.len();
    assert_eq!(w.len(), P * n);
    let (w0, rest) = w.split_at_mut(n);
    w0.fill(1.0);
    rest.fill(0.0);
    if let Some(d) = dw.as_deref_mut() {
        assert_eq!(d.len(), P * n);
        if P == 1 {
            d.fill(0.0);
        }
    }
    for level in 2..=P {
        if level == P {
            if let Some(d) = dw.as_deref_mut() {
                // w holds the order-(P − 1) weights v_0 … v_{P−2}; v_{−1} = v_{P−1} = 0.
                for k in 0..P {
                    for c in 0..n {
                        let hi = if k + 1 < P { w[k * n + c] } else { 0.0 };
                        let lo = if k > 0 { w[(k - 1) * n + c] } else { 0.0 };
                        d[k * n + c] = lo - hi;
                    }
                }
            }
        }
        let inv = RECIPROCALS[level - 1];
        let nf = level as f64;
        for k in (1..level).rev() {
            let (lo, hi) = w.split_at_mut(k * n);
            let (below, cur) = (&lo[(k - 1) * n..], &mut hi[..n]);
            for ((wk, &wl), &tc) in cur.iter_mut().zip(below).zip(t) {
                let x = tc + k as f64;
                *wk = (x * *wk + (nf - x) * wl) * inv;
            }
        }
        for (w0, &tc) in w[..n].iter_mut().zip(t) {
            *w0 = tc * *w0 * inv;
        }
    }
}

/// Offset of index j = 0 in a [`wrap_table`]: every first index j0 ≥ −⌈MAX_ORDER/2⌉.
pub const WRAP_OFFSET: usize = MAX_ORDER;

/// Table of j mod m for j = −[`WRAP_OFFSET`] … m + 2 MAX_ORDER, times `stride` (the flat
/// offset of that mesh line), so that the p indices of a charge are table reads instead of
/// integer divisions.
pub fn wrap_table(m: usize, stride: usize) -> Vec<usize> {
    (0..m + 3 * MAX_ORDER).map(|t| (t as i64 - WRAP_OFFSET as i64).rem_euclid(m as i64) as usize * stride).collect()
}

/// Per charge: the order-`P` weights along x, y, z and the flat mesh offsets they apply to
/// (z and y offsets already multiplied by their strides, so that a mesh point is
/// `iz[c] + iy[b] + ix[a]`). Sized for its order (~60 P bytes, [`stencil_bytes`]): at 10⁵
/// charges they are not kept between the assignment and the interpolation
/// ([`super::KEEP_STENCIL_BYTES`]).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct Stencil<const P: usize> {
    /// Weights W_p along x, y, z.
    pub w: [[f64; P]; 3],
    /// Derivatives ∂W_p/∂u of the weights along x, y, z (analytical differentiation only;
    /// left as they were otherwise).
    pub dw: [[f64; P]; 3],
    /// Flat offsets along x, y, z (u32: less memory to stream).
    pub idx: [[u32; P]; 3],
}

/// Bytes of one [`Stencil`] of order `p`: weights and derivatives 48 p, offsets 12 p, padded
/// to a whole number of f64 words.
pub const fn stencil_bytes(p: usize) -> usize {
    (60 * p).next_multiple_of(8)
}

/// Storage for stencils of any order, kept between calls (the order is a type parameter of
/// the loops, so the storage is plain words).
#[derive(Clone, Debug, Default)]
pub struct StencilStore(Vec<f64>);

impl StencilStore {
    /// Room for `n` stencils of order `P`, grown if needed: what an earlier call of the same
    /// order and size wrote is still there (the interpolation reads the assignment's).
    pub fn slots<const P: usize>(&mut self, n: usize) -> &mut [Stencil<P>] {
        const { assert!(std::mem::size_of::<Stencil<P>>().is_multiple_of(std::mem::size_of::<f64>()) && std::mem::align_of::<Stencil<P>>() <= std::mem::align_of::<f64>()) };
        let words = n * (std::mem::size_of::<Stencil<P>>() / std::mem::size_of::<f64>());
        if self.0.len() < words {
            self.0.resize(words, 0.0);
        }
        // SAFETY: the words are initialised, aligned for a stencil (asserted above) and
        // borrowed exclusively; every bit pattern is a valid stencil (f64 and u32 fields).
        unsafe { std::slice::from_raw_parts_mut(self.0.as_mut_ptr().cast::<Stencil<P>>(), n) }
    }
}

/// Fills `order` with the charge indices sorted by the mesh row (z, then y) of their mesh
/// coordinates u = s M (`frac` the fractional coordinates s, `m` the mesh size M; stable:
/// ties keep index order), by counting sort into `counts` (scratch, resized to M_y M_z + 1).
/// Deterministic, O(n + M_y M_z), no allocation once sized.
pub fn mesh_order(frac: &[[f64; 3]], m: [usize; 3], counts: &mut Vec<u32>, keys: &mut Vec<u32>, order: &mut Vec<u32>) {
    let rows = m[1] * m[2];
    counts.clear();
    counts.resize(rows + 1, 0);
    keys.clear();
    keys.extend(frac.iter().map(|f| {
        let y = ((f[1] * m[1] as f64).floor() as i64).rem_euclid(m[1] as i64) as usize;
        let z = ((f[2] * m[2] as f64).floor() as i64).clamp(0, m[2] as i64 - 1) as usize;
        (z * m[1] + y) as u32
    }));
    for &k in keys.iter() {
        counts[k as usize + 1] += 1;
    }
    for r in 0..rows {
        counts[r + 1] += counts[r];
    }
    order.clear();
    order.resize(frac.len(), 0);
    for (i, &k) in keys.iter().enumerate() {
        let slot = &mut counts[k as usize];
        order[*slot as usize] = i as u32;
        *slot += 1;
    }
}

/// The per-charge inputs of the mesh passes in visiting order: `u[k]` = s M, the mesh
/// coordinates of charge `order[k]` (`frac` its fractional coordinates s, `m` the mesh size),
/// and `qv[k]` its charge \[C\]. One pass of independent loads (the misses overlap), so that the
/// stencil loops read their inputs in sequence; on the workers of `pool` if given.
pub fn gather_visits(pool: Option<&rayon::ThreadPool>, order: &[u32], frac: &[[f64; 3]], q: &[f64], m: [usize; 3], u: &mut Vec<[f64; 3]>, qv: &mut Vec<f64>) {
    let mf = m.map(|x| x as f64);
    u.resize(order.len(), [0.0; 3]);
    qv.resize(order.len(), 0.0);
    crate::parallel::for_chunks_mut(pool, u, INTERPOLATE_CHUNK, |lo, c| {
        for (v, &i) in c.iter_mut().zip(&order[lo..]) {
            let f = frac[i as usize];
            *v = [f[0] * mf[0], f[1] * mf[1], f[2] * mf[2]];
        }
    });
    crate::parallel::for_chunks_mut(pool, qv, INTERPOLATE_CHUNK, |lo, c| {
        for (v, &i) in c.iter_mut().zip(&order[lo..]) {
            *v = q[i as usize];
        }
    });
}

/// Sets (`ADD` false) or adds to (`ADD` true) `forces[order[k]]` the value `visits[k]` of
/// the mesh passes, on the workers of `pool` if given (`order` a permutation: each row is
/// written once, so the bits do not depend on the workers).
pub fn scatter_visits<const ADD: bool>(pool: Option<&rayon::ThreadPool>, order: &[u32], visits: &[[f64; 3]], forces: &mut [[f64; 3]]) {
    assert!(order.len() == visits.len() && order.len() <= forces.len(), "one visit per charge");
    let run = |o: &[u32], v: &[[f64; 3]], rows: &ForceRows| {
        for (&i, &v) in o.iter().zip(v) {
            rows.put::<ADD>(i as usize, v);
        }
    };
    let rows = ForceRows(crate::parallel::SharedMut::new(forces));
    match pool {
        Some(pool) => {
            use rayon::prelude::*;
            pool.install(|| order.par_chunks(INTERPOLATE_CHUNK).zip(visits.par_chunks(INTERPOLATE_CHUNK)).for_each(|(o, v)| run(o, v, &rows)));
        }
        None => run(order, visits, &rows),
    }
}

/// Start and end (in the visiting order) of the charges of mesh row `r` (z M_y + y), from
/// the counts that [`mesh_order`] leaves (each row's end).
#[inline]
pub fn row_bounds(counts: &[u32], r: usize) -> (usize, usize) {
    (if r == 0 { 0 } else { counts[r - 1] as usize }, counts[r] as usize)
}

/// Computes the stencil of every charge from its mesh coordinates `u` (fractional
/// coordinate × mesh size) and assigns q W_p onto the real mesh `rho` (\[z\]\[y\]\[x\], added to;
/// each term formed in f64 and added in the mesh's type `T`);
/// marks the z-planes touched in `planes`. `wrap` are the tables of [`wrap_table`] for
/// x, y, z with strides 1, M_x, M_x M_y. The charges `q` \[C\] and their `u` are in visiting
/// order ([`gather_visits`] after [`mesh_order`], whose `counts` these are); `st[k]`, if
/// given, receives the stencil of the k-th visit (for [`interpolate`] and
/// [`interpolate_gradient`]; without it each block's stencils live in scratch only, and the
/// interpolation computes them again, [`interpolate_at`], [`interpolate_gradient_at`]).
/// `mesh` is the mesh size; `scratch` one entry per worker (grown here); on the workers of
/// `pool` if given.
///
/// With several workers, each owns a range of mesh rows along y (in every plane) and adds, in
/// the visiting order, the terms of every charge whose stencil reaches them: its own rows'
/// charges and a halo of neighbouring rows' (their stencils computed again, not stored). Each
/// mesh value is therefore the sum of its terms in visiting order whatever the number of
/// workers: the same bits.
#[allow(clippy::too_many_arguments)]
pub fn assign<const P: usize, T: MeshReal>(pool: Option<&rayon::ThreadPool>, u: &[[f64; 3]], q: &[f64], counts: &[u32], mesh: [usize; 3], wrap: &[Vec<usize>; 3], scratch: &mut Vec<AssignScratch>, st: Option<&mut [Stencil<P>]>, rho: &mut [T], planes: &mut [bool], derivatives: bool) {
    use rayon::prelude::*;
    let n = u.len();
    assert_eq!(q.len(), n, "a charge per visit");
    let [mx, my, mz] = mesh;
    let plane_len = mx * my;
    assert!(st.as_ref().is_none_or(|st| st.len() >= n) && rho.len() == plane_len * mz && rho.len() < u32::MAX as usize, "stencils for every charge, a mesh of M_x M_y M_z < 2^32 points");
    assert!(counts.len() > my * mz && counts[my * mz - 1] as usize == n, "counts of mesh_order for this mesh");
    assert!(planes.len() >= mz, "a flag per plane");
    let workers = pool.map_or(1, |p| p.current_num_threads()).clamp(1, my);
    if scratch.len() < workers {
        scratch.resize_with(workers, AssignScratch::default);
    }
    let (st_all, rho_all) = (st.map(|st| crate::parallel::SharedMut::new(&mut st[..n])), crate::parallel::SharedMut::new(rho));
    let work = |t: usize, sc: &mut AssignScratch| {
        sc.planes.clear();
        sc.planes.resize(mz, false);
        let rows = my * t / workers..my * (t + 1) / workers;
        // SAFETY: the workers' rows partition the mesh rows: each writes only the mesh rows,
        // and the stencils of the charges, of its own rows.
        unsafe { assign_rows::<P, T>(u, q, counts, mesh, wrap, sc, st_all.as_ref(), &rho_all, rows, derivatives) };
    };
    match pool {
        Some(pool) if workers > 1 => pool.install(|| scratch[..workers].par_iter_mut().enumerate().for_each(|(t, sc)| work(t, sc))),
        _ => work(0, &mut scratch[0]),
    }
    for sc in &scratch[..workers] {
        for (p, &s) in planes.iter_mut().zip(&sc.planes) {
            *p |= s;
        }
    }
}

/// Assigns the terms that fall on the mesh rows `rows` (along y, in every plane): see
/// [`assign`].
///
/// # Safety
/// No one else writes the mesh rows `rows` of `rho`, nor the stencils of the charges in those
/// rows, during the call.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn assign_rows<const P: usize, T: MeshReal>(u: &[[f64; 3]], q: &[f64], counts: &[u32], mesh: [usize; 3], wrap: &[Vec<usize>; 3], sc: &mut AssignScratch, st: Option<&crate::parallel::SharedMut<Stencil<P>>>, rho: &crate::parallel::SharedMut<T>, rows: std::ops::Range<usize>, derivatives: bool) {
    let [mx, my, mz] = mesh;
    let plane_len = mx * my;
    let (ya, yb) = (rows.start, rows.end);
    if ya == 0 && yb == my {
        // All rows: every charge once, every term. In blocks of charges: the weights of a block
        // axis by axis (vectorised across its charges), then its stencils onto the mesh while
        // they are in cache (whole arrays at a time, the stencils of 10⁵ charges went three
        // times through memory before the mesh pass).
        let n = u.len();
        for start in (0..n).step_by(ASSIGN_BLOCK) {
            let nb = ASSIGN_BLOCK.min(n - start);
            let sts = match st {
                Some(st) => st.range(start..start + nb),
                None => &mut sc.block.slots::<P>(nb)[..],
            };
            stencils::<P>(&u[start..start + nb], wrap, &mut sc.weights, sts, derivatives);
            deposit_raw::<P, false, T>(&q[start..start + nb], sts, rho.as_ptr(), rho.len(), &mut sc.planes, plane_len, 0..0);
        }
        return;
    }
    // Rows that reach row Y: charges in rows y ∈ [Y − ⌈P/2⌉, Y + ⌊P/2⌋] (module docs: a charge
    // in row y covers j0 … j0 + P − 1 with j0 = ⌈u − P/2⌉, u ∈ [y, y + 1)), one more each
    // side for rounding at the row edges.
    let (halo_lo, halo_hi) = (P.div_ceil(2) + 1, P / 2 + 1);
    let (lo, hi) = (ya as i64 - halo_lo as i64, (yb + halo_hi) as i64);
    // The rows walked in each plane, in increasing order (so in visiting order).
    let spans: [(usize, usize); 2] = if hi - lo >= my as i64 {
        [(0, my), (0, 0)]
    } else if lo < 0 {
        [(0, hi as usize), ((lo + my as i64) as usize, my)]
    } else if hi > my as i64 {
        [(0, (hi - my as i64) as usize), (lo as usize, my)]
    } else {
        [(lo as usize, hi as usize), (0, 0)]
    };
    let own = (ya * mx) as u32..(yb * mx) as u32;
    for z in 0..mz {
        for &(y0, y1) in spans.iter().filter(|s| s.0 < s.1) {
            // The halo rows below, the own rows, the halo rows above.
            let (o0, o1) = (y0.max(ya).min(y1), y1.min(yb).max(y0.max(ya).min(y1)));
            for (r0, r1, mine) in [(y0, o0, false), (o0, o1, true), (o1, y1, false)] {
                if r0 >= r1 {
                    continue;
                }
                let (c0, _) = row_bounds(counts, z * my + r0);
                let (_, c1) = row_bounds(counts, z * my + r1 - 1);
                for start in (c0..c1).step_by(ASSIGN_BLOCK) {
                    let nb = ASSIGN_BLOCK.min(c1 - start);
                    // The charges of own rows keep their stencils (if asked); the halo's go to
                    // scratch.
                    let sts = match st {
                        Some(st) if mine => st.range(start..start + nb),
                        _ => &mut sc.block.slots::<P>(nb)[..],
                    };
                    stencils::<P>(&u[start..start + nb], wrap, &mut sc.weights, sts, derivatives);
                    deposit_raw::<P, true, T>(&q[start..start + nb], sts, rho.as_ptr(), rho.len(), &mut sc.planes, plane_len, own.clone());
                }
            }
        }
    }
}

/// Per-worker scratch of [`assign`].
#[derive(Clone, Debug, Default)]
pub struct AssignScratch {
    weights: WeightScratch,
    block: StencilStore,
    planes: Vec<bool>,
}

/// The stencils `sts` of the visits at mesh coordinates `u` (one block, at most
/// [`ASSIGN_BLOCK`]): weights axis by axis, vectorised across the block.
#[inline(always)]
fn stencils<const P: usize>(u: &[[f64; 3]], wrap: &[Vec<usize>; 3], ws: &mut WeightScratch, sts: &mut [Stencil<P>], derivatives: bool) {
    let nb = u.len();
    let half = 0.5 * P as f64;
    ws.t.resize(ASSIGN_BLOCK, 0.0);
    ws.w.resize(P * ASSIGN_BLOCK, 0.0);
    ws.dw.resize(P * ASSIGN_BLOCK, 0.0);
    for d in 0..3 {
        let tab = &wrap[d];
        for ((t, s), ui) in ws.t[..nb].iter_mut().zip(sts.iter_mut()).zip(u) {
            let ud = ui[d];
            let j = (ud - half).ceil();
            *t = j - ud + half;
            let j0 = j as i64;
            let at = j0 + WRAP_OFFSET as i64;
            // Positions are wrapped (x, y) or inside the box (z), so `at` is always in the
            // table; the slow path only guards against misuse.
            if at >= 0 && (at as usize) + P <= tab.len() {
                for k in 0..P {
                    s.idx[d][k] = tab[at as usize + k] as u32;
                }
            } else {
                let m = (tab.len() - 3 * MAX_ORDER) as i64;
                let stride = if m > 1 { tab[WRAP_OFFSET + 1] } else { 1 };
                for k in 0..P {
                    s.idx[d][k] = ((j0 + k as i64).rem_euclid(m) as usize * stride) as u32;
                }
            }
        }
        let (w, dw) = (&mut ws.w[..P * nb], &mut ws.dw[..P * nb]);
        bspline_weights_and_derivatives::<P>(&ws.t[..nb], w, if derivatives { Some(&mut *dw) } else { None });
        for (c, s) in sts.iter_mut().enumerate() {
            for k in 0..P {
                s.w[d][k] = w[k * nb + c];
            }
            if derivatives {
                for k in 0..P {
                    s.dw[d][k] = dw[k * nb + c];
                }
            }
        }
    }
}

/// Adds q W_p of the visits (charges `q` [C], stencils `sts`) onto `rho` and marks their
/// planes; with `OWNED`, only the terms whose y row offset lies in `own` (flat offsets y M_x).
///
/// # Safety
/// `rho` points to `len` values that no one else touches during the call (with `OWNED`: at
/// the rows `own` of every plane).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn deposit_raw<const P: usize, const OWNED: bool, T: MeshReal>(q: &[f64], sts: &[Stencil<P>], rho: *mut T, len: usize, planes: &mut [bool], plane_len: usize, own: std::ops::Range<u32>) {
    for (&qi, s) in q.iter().zip(sts.iter()) {
        // Local copies: the stores into rho would otherwise force reloads of the stencil.
        let (w, idx) = (s.w, s.idx);
        let wx: [f64; P] = std::array::from_fn(|a| w[0][a]);
        // An x run that does not wrap is contiguous (one bounds check, vector code).
        let x0 = idx[0][0] as usize;
        let contiguous = idx[0][P - 1] as usize == x0 + P - 1;
        for c in 0..P {
            let oz = idx[2][c] as usize;
            let wz = qi * w[2][c];
            let mut touched = !OWNED;
            for b in 0..P {
                if OWNED && !own.contains(&idx[1][b]) {
                    continue;
                }
                touched = true;
                let base = oz + idx[1][b] as usize;
                let wyz = wz * w[1][b];
                if contiguous {
                    assert!(base + x0 + P <= len, "stencil outside the mesh");
                    let row = std::slice::from_raw_parts_mut(rho.add(base + x0), P);
                    for a in 0..P {
                        row[a] += T::of(wyz * wx[a]);
                    }
                } else {
                    for a in 0..P {
                        let k = base + idx[0][a] as usize;
                        assert!(k < len, "stencil outside the mesh");
                        *rho.add(k) += T::of(wyz * wx[a]);
                    }
                }
            }
            if touched {
                planes[oz / plane_len] = true;
            }
        }
    }
}

/// Charges per block of [`assign`].
const ASSIGN_BLOCK: usize = 256;

/// Sets `out[k]` = s_k Σ_mesh W_p(r_k) E, s_k = q_k × `scale`, for the three field
/// components stored together per mesh point (one pass for all three; the sums along x in
/// the mesh's type `T`, the rest in f64), on the workers of `pool` if given (charges in
/// chunks; the same bits). `st[k]` is the stencil of the k-th
/// visit, as [`assign`] left them, `q` \[C\] and `out` in the same visiting order
/// ([`scatter_visits`] takes `out` back to the particles).
pub fn interpolate<const P: usize, T: MeshReal>(pool: Option<&rayon::ThreadPool>, st: &[Stencil<P>], q: &[f64], scale: f64, field: &[[T; 3]], out: &mut [[f64; 3]]) {
    in_chunks(pool, st, q, out, |s, q, o| interpolate_with::<P, T>(s, q, scale, field, o));
}

/// Runs `run(stencils, charges, out)` on matching chunks of the visits, on `pool` if given.
fn in_chunks<const P: usize>(pool: Option<&rayon::ThreadPool>, st: &[Stencil<P>], q: &[f64], out: &mut [[f64; 3]], run: impl Fn(&[Stencil<P>], &[f64], &mut [[f64; 3]]) + Sync) {
    let n = out.len();
    assert!(st.len() >= n && q.len() == n, "a stencil and a charge per visit");
    match pool {
        Some(pool) => {
            use rayon::prelude::*;
            pool.install(|| st[..n].par_chunks(INTERPOLATE_CHUNK).zip(q.par_chunks(INTERPOLATE_CHUNK)).zip(out.par_chunks_mut(INTERPOLATE_CHUNK)).for_each(|((s, q), o)| run(s, q, o)));
        }
        None => run(&st[..n], q, out),
    }
}

/// Runs `run(stencils, charges, out)` on blocks of the visits at mesh coordinates `u`, their
/// stencils computed again as [`assign`] did (the same function of the same coordinates: the
/// same bits), one contiguous part of the visits per worker of `pool`, `scratch` one entry
/// per worker (grown here).
#[allow(clippy::too_many_arguments)]
fn at_visits<const P: usize>(pool: Option<&rayon::ThreadPool>, u: &[[f64; 3]], wrap: &[Vec<usize>; 3], scratch: &mut Vec<AssignScratch>, derivatives: bool, q: &[f64], out: &mut [[f64; 3]], run: impl Fn(&[Stencil<P>], &[f64], &mut [[f64; 3]]) + Sync) {
    let n = out.len();
    assert!(u.len() == n && q.len() == n, "coordinates and a charge per visit");
    let workers = pool.map_or(1, |p| p.current_num_threads()).clamp(1, n.div_ceil(ASSIGN_BLOCK).max(1));
    if scratch.len() < workers {
        scratch.resize_with(workers, AssignScratch::default);
    }
    let work = |sc: &mut AssignScratch, lo: usize, out: &mut [[f64; 3]]| {
        for start in (0..out.len()).step_by(ASSIGN_BLOCK) {
            let nb = ASSIGN_BLOCK.min(out.len() - start);
            let AssignScratch { weights, block, .. } = sc;
            let sts = block.slots::<P>(nb);
            stencils::<P>(&u[lo + start..lo + start + nb], wrap, weights, sts, derivatives);
            run(sts, &q[lo + start..lo + start + nb], &mut out[start..start + nb]);
        }
    };
    match pool {
        Some(pool) if workers > 1 => {
            use rayon::prelude::*;
            let part = n.div_ceil(workers);
            pool.install(|| scratch[..workers].par_iter_mut().zip(out.par_chunks_mut(part)).enumerate().for_each(|(t, (sc, o))| work(sc, t * part, o)));
        }
        _ => work(&mut scratch[0], 0, out),
    }
}

/// [`interpolate`] with the stencils computed again from the visits' mesh coordinates `u`
/// (an [`assign`] that did not keep them); `wrap` and `scratch` as for [`assign`].
#[allow(clippy::too_many_arguments)]
pub fn interpolate_at<const P: usize, T: MeshReal>(pool: Option<&rayon::ThreadPool>, u: &[[f64; 3]], wrap: &[Vec<usize>; 3], scratch: &mut Vec<AssignScratch>, q: &[f64], scale: f64, field: &[[T; 3]], out: &mut [[f64; 3]]) {
    at_visits::<P>(pool, u, wrap, scratch, false, q, out, |s, q, o| interpolate_with::<P, T>(s, q, scale, field, o));
}

/// [`interpolate_gradient`] with the stencils computed again from the visits' mesh
/// coordinates `u` (an [`assign`] that did not keep them); `wrap` and `scratch` as for
/// [`assign`].
#[allow(clippy::too_many_arguments)]
pub fn interpolate_gradient_at<const P: usize, T: MeshReal>(pool: Option<&rayon::ThreadPool>, u: &[[f64; 3]], wrap: &[Vec<usize>; 3], scratch: &mut Vec<AssignScratch>, q: &[f64], scale: f64, grad_map: [[f64; 3]; 3], pot: &[T], out: &mut [[f64; 3]]) {
    at_visits::<P>(pool, u, wrap, scratch, true, q, out, |s, q, o| interpolate_gradient_with::<P, T>(s, q, scale, grad_map, pot, o));
}

/// The force rows that the chunks of [`scatter_visits`] write, each row from one chunk.
struct ForceRows<'a>(crate::parallel::SharedMut<'a, [f64; 3]>);

impl ForceRows<'_> {
    #[inline(always)]
    fn put<const ADD: bool>(&self, i: usize, v: [f64; 3]) {
        // SAFETY: `scatter_visits` hands each chunk a part of `order`, a permutation: no
        // two chunks write the same row.
        let f = unsafe { self.0.get(i) };
        if ADD {
            add3(f, v);
        } else {
            *f = v;
        }
    }
}

/// Charges per task of the threaded interpolation and scatter.
const INTERPOLATE_CHUNK: usize = 2048;

#[inline(always)]
fn add3(f: &mut [f64; 3], v: [f64; 3]) {
    f[0] += v[0];
    f[1] += v[1];
    f[2] += v[2];
}

#[inline(always)]
fn interpolate_with<const P: usize, T: MeshReal>(st: &[Stencil<P>], q: &[f64], scale: f64, field: &[[T; 3]], out: &mut [[f64; 3]]) {
    for ((s, &qi), o) in st.iter().zip(q).zip(out) {
        let (mut fx, mut fy, mut fz) = (0.0, 0.0, 0.0);
        let x0 = s.idx[0][0] as usize;
        let contiguous = s.idx[0][P - 1] as usize == x0 + P - 1;
        // The sums along x in the mesh's type, as for the gradient.
        let wx: [T; P] = std::array::from_fn(|a| T::of(s.w[0][a]));
        for c in 0..P {
            let oz = s.idx[2][c] as usize;
            for b in 0..P {
                let base = oz + s.idx[1][b] as usize;
                let wyz = s.w[2][c] * s.w[1][b];
                // Same products and sums in the same order on both paths (same bits).
                let [sx, sy, sz] = if contiguous {
                    let row = &field[base + x0..base + x0 + P];
                    row_sum::<P, T>(&wx, |a| row[a])
                } else {
                    row_sum::<P, T>(&wx, |a| field[base + s.idx[0][a] as usize])
                };
                fx += wyz * sx.f64();
                fy += wyz * sy.f64();
                fz += wyz * sz.f64();
            }
        }
        let k = qi * scale;
        *o = [k * fx, k * fy, k * fz];
    }
}

/// Analytical differentiation: sets `out[k]` = −s_k Σ_d M_d b_d ∂φ/∂u_d, the gradient of
/// the interpolated mesh potential φ(r_k) = Σ_mesh W_p(r_k − r_j) φ_j (`pot`, one value per
/// mesh point) in mesh coordinates u_d = M_d b_d · r, s_k = q_k × `scale`; `grad_map[d]` =
/// M_d b_d [1/m]; on the workers of `pool` if given (the same bits). Uses the stencils'
/// weights and derivative weights ([`assign`] with `derivatives`); visiting order as for
/// [`interpolate`].
#[allow(clippy::too_many_arguments)]
pub fn interpolate_gradient<const P: usize, T: MeshReal>(pool: Option<&rayon::ThreadPool>, st: &[Stencil<P>], q: &[f64], scale: f64, grad_map: [[f64; 3]; 3], pot: &[T], out: &mut [[f64; 3]]) {
    in_chunks(pool, st, q, out, |s, q, o| interpolate_gradient_with::<P, T>(s, q, scale, grad_map, pot, o));
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn interpolate_gradient_with<const P: usize, T: MeshReal>(st: &[Stencil<P>], q: &[f64], scale: f64, grad_map: [[f64; 3]; 3], pot: &[T], out: &mut [[f64; 3]]) {
    for ((s, &qi), o) in st.iter().zip(q).zip(out) {
        let (mut gx, mut gy, mut gz) = (0.0, 0.0, 0.0);
        let x0 = s.idx[0][0] as usize;
        let contiguous = s.idx[0][P - 1] as usize == x0 + P - 1;
        // The sums along x run in the mesh's type (for f32, in vector lanes without a
        // conversion per point: the run's value is itself rounded to f32); the rest in f64.
        let (wx, dwx): ([T; P], [T; P]) = (std::array::from_fn(|a| T::of(s.w[0][a])), std::array::from_fn(|a| T::of(s.dw[0][a])));
        for c in 0..P {
            let oz = s.idx[2][c] as usize;
            let (wz, dz) = (s.w[2][c], s.dw[2][c]);
            for b in 0..P {
                let base = oz + s.idx[1][b] as usize;
                let (mut s0, mut s1) = (T::zero(), T::zero());
                if contiguous {
                    let row = &pot[base + x0..base + x0 + P];
                    for a in 0..P {
                        s0 += wx[a] * row[a];
                        s1 += dwx[a] * row[a];
                    }
                } else {
                    for a in 0..P {
                        let v = pot[base + s.idx[0][a] as usize];
                        s0 += wx[a] * v;
                        s1 += dwx[a] * v;
                    }
                }
                let (s0, s1) = (s0.f64(), s1.f64());
                let (wy, dy) = (s.w[1][b], s.dw[1][b]);
                gx += wz * wy * s1;
                gy += wz * dy * s0;
                gz += dz * wy * s0;
            }
        }
        let k = -qi * scale;
        *o = std::array::from_fn(|e| k * (grad_map[0][e] * gx + grad_map[1][e] * gy + grad_map[2][e] * gz));
    }
}

/// Σ_a w_a E(a) over the P points of one x run, E(a) the field at its a-th point.
#[inline(always)]
fn row_sum<const P: usize, T: MeshReal>(w: &[T; P], e: impl Fn(usize) -> [T; 3]) -> [T; 3] {
    let mut s = [T::zero(); 3];
    for a in 0..P {
        let (e, w) = (e(a), w[a]);
        s[0] += w * e[0];
        s[1] += w * e[1];
        s[2] += w * e[2];
    }
    s
}

/// Runs `$body` with the const order `$P` bound to the runtime order `$p` (1…7).
macro_rules! with_order {
    ($p:expr, $P:ident => $body:expr) => {
        match $p {
            1 => { const $P: usize = 1; $body }
            2 => { const $P: usize = 2; $body }
            3 => { const $P: usize = 3; $body }
            4 => { const $P: usize = 4; $body }
            5 => { const $P: usize = 5; $body }
            6 => { const $P: usize = 6; $body }
            7 => { const $P: usize = 7; $body }
            p => panic!("assignment order must be 1..=7, got {p}"),
        }
    };
}
pub(crate) use with_order;

#[cfg(test)]
mod tests {
    use super::*;

    /// A stable sort by (z row, y row): every index once, keys non-decreasing, ties in index
    /// order; y wraps and z is clamped into the mesh.
    #[test]
    fn mesh_order_sorts_by_row() {
        let m = [4usize, 3, 5];
        let frac: Vec<[f64; 3]> = (0..40).map(|i| [((i * 7) % 13) as f64 * 0.075, ((i * 5) % 11) as f64 * 0.133 - 0.33, ((i * 3) % 17) as f64 * 0.066]).collect();
        let (mut counts, mut keys, mut order) = (Vec::new(), Vec::new(), Vec::new());
        mesh_order(&frac, m, &mut counts, &mut keys, &mut order);
        let key = |f: &[f64; 3]| (((f[2] * 5.0).floor() as i64).clamp(0, 4) * 3 + ((f[1] * 3.0).floor() as i64).rem_euclid(3)) as u32;
        let mut seen = order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..40).collect::<Vec<u32>>());
        for w in order.windows(2) {
            let (a, b) = (key(&frac[w[0] as usize]), key(&frac[w[1] as usize]));
            assert!(a < b || (a == b && w[0] < w[1]), "{w:?}: keys {a} {b}");
        }
    }

    /// The visits come back to their particles: the gather reads each particle once in visiting
    /// order, and the scatter sets (or adds to) each particle's row from its visit, alone or
    /// on a pool.
    #[test]
    fn visits_gather_and_scatter_by_particle() {
        let m = [6usize, 5, 4];
        let n = 5000;
        let frac: Vec<[f64; 3]> = (0..n).map(|i| [((i * 37) % 101) as f64 / 101.0, ((i * 53) % 97) as f64 / 97.0, ((i * 29) % 89) as f64 / 89.0]).collect();
        let q: Vec<f64> = (0..n).map(|i| 1.0 + i as f64).collect();
        let (mut counts, mut keys, mut order) = (Vec::new(), Vec::new(), Vec::new());
        mesh_order(&frac, m, &mut counts, &mut keys, &mut order);
        let (mut u, mut qv) = (Vec::new(), Vec::new());
        gather_visits(None, &order, &frac, &q, m, &mut u, &mut qv);
        for (k, &i) in order.iter().enumerate() {
            let f = frac[i as usize];
            assert_eq!(u[k], [f[0] * 6.0, f[1] * 5.0, f[2] * 4.0]);
            assert_eq!(qv[k], q[i as usize]);
        }
        let visits: Vec<[f64; 3]> = qv.iter().map(|&x| [x, -x, 0.5 * x]).collect();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().expect("pool");
        for p in [None, Some(&pool)] {
            let mut set = vec![[f64::NAN; 3]; n];
            scatter_visits::<false>(p, &order, &visits, &mut set);
            let mut add = vec![[1.0, 2.0, 3.0]; n];
            scatter_visits::<true>(p, &order, &visits, &mut add);
            for i in 0..n {
                let x = q[i];
                assert_eq!(set[i], [x, -x, 0.5 * x], "particle {i}");
                assert_eq!(add[i], [1.0 + x, 2.0 - x, 3.0 + 0.5 * x], "particle {i}");
            }
        }
    }

    /// Interpolation from stencils computed again ([`interpolate_at`],
    /// [`interpolate_gradient_at`]) gives the bits of interpolation from the kept ones, and an
    /// assignment that keeps none the same mesh, with and without a pool (more visits than
    /// one block per worker, so that the parts split blocks differently than the assignment);
    /// on f64 meshes and on an f32 one.
    #[test]
    fn stencils_computed_again_give_the_bits_of_kept_ones() {
        fn check<const P: usize, T: MeshReal>() {
            let m = [12usize, 10, 9];
            let n = 3001;
            let frac: Vec<[f64; 3]> = (0..n).map(|i| [((i * 37) % 101) as f64 / 101.0, ((i * 53) % 97) as f64 / 97.0, 0.25 + 0.5 * ((i * 29) % 89) as f64 / 89.0]).collect();
            let q: Vec<f64> = (0..n).map(|i| if i % 3 == 0 { 2.0 } else { 1.0 }).collect();
            let (mut counts, mut keys, mut order) = (Vec::new(), Vec::new(), Vec::new());
            mesh_order(&frac, m, &mut counts, &mut keys, &mut order);
            let (mut u, mut qv) = (Vec::new(), Vec::new());
            gather_visits(None, &order, &frac, &q, m, &mut u, &mut qv);
            let wrap = [wrap_table(m[0], 1), wrap_table(m[1], m[0]), wrap_table(m[2], m[0] * m[1])];
            let len = m[0] * m[1] * m[2];
            let pot: Vec<T> = (0..len).map(|k| T::of(((k * 7919) % 1013) as f64 / 1013.0 - 0.5)).collect();
            let field: Vec<[T; 3]> = pot.iter().map(|&v| [v, T::one() - v, v * v]).collect();
            let grad_map = [[3.0, 0.1, 0.0], [0.0, 2.0, 0.2], [0.3, 0.0, 1.5]];
            let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().expect("pool");
            for pl in [None, Some(&pool)] {
                let mut scratch = Vec::new();
                let mut store = StencilStore::default();
                let (mut rho_kept, mut rho_dropped) = (vec![T::zero(); len], vec![T::zero(); len]);
                let (mut planes_kept, mut planes_dropped) = (vec![false; m[2]], vec![false; m[2]]);
                assign::<P, T>(pl, &u, &qv, &counts, m, &wrap, &mut scratch, Some(store.slots::<P>(n)), &mut rho_kept, &mut planes_kept, true);
                assign::<P, T>(pl, &u, &qv, &counts, m, &wrap, &mut scratch, None, &mut rho_dropped, &mut planes_dropped, true);
                assert!(rho_kept.iter().zip(&rho_dropped).all(|(a, b)| a.f64().to_bits() == b.f64().to_bits()), "order {P}: the same mesh");
                assert_eq!(planes_kept, planes_dropped);
                assert!(rho_kept.iter().any(|&x| x != T::zero()));
                let (mut a, mut b) = (vec![[0.0; 3]; n], vec![[0.0; 3]; n]);
                interpolate_gradient::<P, T>(pl, store.slots::<P>(n), &qv, 0.7, grad_map, &pot, &mut a);
                interpolate_gradient_at::<P, T>(pl, &u, &wrap, &mut scratch, &qv, 0.7, grad_map, &pot, &mut b);
                assert!(a.iter().zip(&b).all(|(x, y)| x.map(f64::to_bits) == y.map(f64::to_bits)), "order {P}: the same gradient");
                assert!(a.iter().any(|f| f[0] != 0.0));
                interpolate::<P, T>(pl, store.slots::<P>(n), &qv, 0.7, &field, &mut a);
                interpolate_at::<P, T>(pl, &u, &wrap, &mut scratch, &qv, 0.7, &field, &mut b);
                assert!(a.iter().zip(&b).all(|(x, y)| x.map(f64::to_bits) == y.map(f64::to_bits)), "order {P}: the same field");
            }
        }
        check::<3, f64>();
        check::<5, f64>();
        check::<7, f64>();
        check::<5, f32>();
        assert_eq!(std::mem::size_of::<Stencil<3>>(), stencil_bytes(3));
        assert_eq!(std::mem::size_of::<Stencil<4>>(), stencil_bytes(4));
        assert_eq!(std::mem::size_of::<Stencil<7>>(), stencil_bytes(7));
    }

    /// The offsets t = j0 − u + P/2 ∈ [0, 1) of mesh coordinates `us` for order `P`.
    fn offsets<const P: usize>(us: &[f64]) -> Vec<f64> {
        let half = 0.5 * P as f64;
        us.iter().map(|&u| (u - half).ceil() - u + half).collect()
    }

    /// The batched weights carry the bits of the per-charge recursion, for every order.
    #[test]
    fn batched_weights_match_the_recursion_bit_for_bit() {
        fn check<const P: usize>() {
            let us: Vec<f64> = (0..37).map(|k| 3.0 + 0.618_033_988_749_894_9 * k as f64 + 1e-3 * (k * k) as f64).collect();
            let t = offsets::<P>(&us);
            let mut w = vec![f64::NAN; P * us.len()];
            bspline_weights_many::<P>(&t, &mut w);
            for (c, &u) in us.iter().enumerate() {
                let mut one = [0.0; MAX_ORDER];
                bspline_weights_n::<P>(u, &mut one);
                for k in 0..P {
                    assert_eq!(w[k * us.len() + c].to_bits(), one[k].to_bits(), "order {P}, u {u}, k {k}");
                }
            }
        }
        check::<1>();
        check::<2>();
        check::<3>();
        check::<4>();
        check::<5>();
        check::<6>();
        check::<7>();
    }

    /// The derivative weights are ∂W/∂u (central finite difference of the weights, away
    /// from the knots), sum to zero, and the weights come out with the same bits as without.
    #[test]
    fn derivative_weights_are_the_gradient_of_the_weights() {
        fn check<const P: usize>() {
            let us: Vec<f64> = (0..29).map(|k| 4.0 + 0.137 * k as f64 + 0.01).collect();
            let t = offsets::<P>(&us);
            let (mut w, mut dw, mut plain) = (vec![0.0; P * us.len()], vec![0.0; P * us.len()], vec![0.0; P * us.len()]);
            bspline_weights_and_derivatives::<P>(&t, &mut w, Some(&mut dw));
            bspline_weights_many::<P>(&t, &mut plain);
            assert!(w.iter().zip(&plain).all(|(a, b)| a.to_bits() == b.to_bits()));
            let h = 1e-6;
            for (c, &u) in us.iter().enumerate() {
                let (mut wp, mut wm) = ([0.0; MAX_ORDER], [0.0; MAX_ORDER]);
                let (jp, jm) = (bspline_weights_n::<P>(u + h, &mut wp), bspline_weights_n::<P>(u - h, &mut wm));
                if jp != jm {
                    continue; // a knot between u ± h
                }
                let sum: f64 = (0..P).map(|k| dw[k * us.len() + c]).sum();
                assert!(sum.abs() < 1e-14, "order {P}: Σ dW = {sum}");
                for k in 0..P {
                    let fd = (wp[k] - wm[k]) / (2.0 * h);
                    assert!((dw[k * us.len() + c] - fd).abs() < 1e-8, "order {P}, u {u}, k {k}: {} vs {fd}", dw[k * us.len() + c]);
                }
            }
        }
        check::<2>();
        check::<3>();
        check::<4>();
        check::<5>();
        check::<6>();
        check::<7>();
    }

    /// The closed-form cubic weights equal the recursion's to rounding, with the same j0.
    #[test]
    fn cubic_closed_form_matches_recursion() {
        let mut w = [0.0; MAX_ORDER];
        for i in 0..2000 {
            let u = -7.3 + 0.01137 * i as f64;
            let j0 = bspline_weights_n::<4>(u, &mut w);
            let (c, k0) = cubic_weights(u);
            assert_eq!(j0, k0, "u = {u}");
            for a in 0..4 {
                assert!((c[a] - w[a]).abs() <= 4e-16, "u = {u}, a = {a}: {} vs {}", c[a], w[a]);
            }
        }
    }

    #[test]
    fn partition_of_unity_and_known_values() {
        let mut w = [0.0; MAX_ORDER];
        for p in 1..=MAX_ORDER {
            for &u in &[0.0, 0.3, 0.5, 0.77, 3.999, -1.25] {
                bspline_weights(p, u, &mut w);
                let s: f64 = w[..p].iter().sum();
                assert!((s - 1.0).abs() < 1e-14, "p={p} u={u} sum={s}");
                assert!(w[..p].iter().all(|&x| x >= 0.0));
            }
        }
        // p = 3 at the mesh point: (1/8, 3/4, 1/8) centred on j = u.
        let j0 = bspline_weights(3, 5.0, &mut w);
        assert_eq!(j0, 4);
        assert!((w[0] - 0.125).abs() < 1e-15 && (w[1] - 0.75).abs() < 1e-15 && (w[2] - 0.125).abs() < 1e-15);
        // p = 2 (cloud in cell).
        let j0 = bspline_weights(2, 2.25, &mut w);
        assert_eq!(j0, 2);
        assert!((w[0] - 0.75).abs() < 1e-15 && (w[1] - 0.25).abs() < 1e-15);
        // First moment: Σ w_k (j0 + k) = u for every order (the splines are centred).
        for p in 1..=MAX_ORDER {
            let u = 7.37;
            let j0 = bspline_weights(p, u, &mut w);
            let m: f64 = (0..p).map(|k| w[k] * (j0 + k as i64) as f64).sum();
            if p > 1 {
                assert!((m - u).abs() < 1e-12, "p={p} m={m}");
            }
        }
    }
}
