//! Real-space (short-range) part of P3M: erfc-screened pairs within r_c over a cell list.
//!
//! U_ij = k_e q_i q_j erfc(α r)/r,  F_i = k_e q_i q_j [erfc(αr)/r² + (2α/√π) e^{−α²r²}/r] r̂,
//! r = |r_i − r_j − n| for every lattice image n with r < r_c (any r_c: the cell stencil is
//! wide enough, and self-images i = j, n ≠ 0 are included).
//!
//! Kernel. With t = α² r², erfc(αr)/r = 1/r − α E1(t) and the force factor is
//! 1/r³ + α³ E2(t), where E1(t) = erf(√t)/√t and E2 = 2 E1'(t) are entire functions of t.
//! They are tabulated once per α as degree-5 polynomials on intervals of width 1/16 in t
//! (Chebyshev interpolation; absolute error below 1e-14), so a pair costs one sqrt, one
//! division and two short Horner sums, and there is no singular point to interpolate.
//!
//! Neighbour structure. General case: a cell list rebuilt on every call (counting sort, no
//! allocation once sized). Cells are at least r_c/2 wide; a half stencil visits each pair
//! once. Periodic axes wrap with an explicit lattice shift, so cells with several images in
//! range (small boxes, triclinic cells) are handled exactly. The slab's z axis is not periodic.
//!
//! Slab with r_c (1 + [`SKIN`]) < min(L_x, L_y)/2 (the usual case): a pair list with a skin,
//! kept while no charge has moved more than half the skin since it was built, less the
//! displacement c that all share (granular charges move little between evaluations), so that
//! a call visits ~1.7 candidates per pair instead of ~4.6. Any common c keeps the list exact:
//! an unlisted pair was farther than r_c + s apart, and since then its separation changed by
//! |d_i − d_j| ≤ |d_i − c| + |d_j − c| ≤ s. c is the centre of the displacements' bounding
//! box. On the reference bed the fastest grains' own motion outweighs the flow's, so this
//! saves little there (88 → 84 builds in 643 evaluations at a skin of 0.1 r_c, `chargedem bench`); a
//! bed that drifts as a whole keeps its list. Each pair's separation is the minimum image of
//! the current positions and the list is in a canonical order (i ascending, then j
//! ascending), so the forces do not depend on when the list was built: a run continued from
//! a checkpoint (fresh list) gives the same bits.

use super::super::special::{erf, FRAC_1_SQRT_PI};

const DEG: usize = 5;
const NCOEF: usize = DEG + 1;
const DT: f64 = 1.0 / 16.0;

/// Cells per cutoff length along each axis of the cell list.
const SUBDIVISION: f64 = 2.0;

/// Skin of the slab pair list as a fraction of r_c. A list build costs ~3.4 pair sums; 0.2
/// against 0.1 halves the builds (84 → 42 in 643 evaluations of the reference bed, 14 → 7 in
/// 98 at N = 10⁵) for 1.3× the listed pairs: the real space per evaluation 0.288–0.300 →
/// 0.253–0.274 ms at N = 1000, 36.5 → 34.1 ms at 10⁵; 0.25 and 0.3 were no better
/// (docs/performance.md). The forces do not depend on it.
pub const SKIN: f64 = 0.2;

/// Tabulated E1(t) = erf(√t)/√t and E2(t) = 2 E1'(t) on [0, t_max].
#[derive(Clone, Debug)]
pub struct ScreenTable {
    coef: Vec<[f64; 2 * NCOEF]>,
    t_max: f64,
    /// Index of the last interval, as a float (the clamp of [`ScreenTable::eval`]).
    last: f64,
}

/// E1(t), E2(t) evaluated accurately (series below t = 2, closed form above).
pub fn e1_e2(t: f64) -> (f64, f64) {
    let c = 2.0 * FRAC_1_SQRT_PI;
    if t < 2.0 {
        // E1 = c Σ (−t)^n / (n! (2n+1)),  E2 = c Σ_{n≥1} 2n (−1)^n t^{n−1} / (n! (2n+1)).
        let (mut e1, mut e2) = (0.0, 0.0);
        let mut pw = 1.0; // (−t)^n / n!
        for n in 0..40 {
            let nf = n as f64;
            e1 += pw / (2.0 * nf + 1.0);
            if n + 1 < 40 {
                // term for E2 at index n+1: 2(n+1)(−1)^{n+1} t^n / ((n+1)! (2n+3)) = −2 pw/(2n+3)
                e2 += -2.0 * pw / (2.0 * nf + 3.0);
            }
            pw *= -t / (nf + 1.0);
        }
        (c * e1, c * e2)
    } else {
        let s = t.sqrt();
        let e1 = erf(s) / s;
        let e2 = c * (-t).exp() / t - e1 / t;
        (e1, e2)
    }
}

impl ScreenTable {
    /// Tabulates on [0, t_max] (t_max = α² r_c² of the solver, dimensionless).
    pub fn new(t_max: f64) -> ScreenTable {
        let nint = ((t_max / DT).ceil() as usize).max(1) + 1;
        let mut coef = Vec::with_capacity(nint);
        // Chebyshev nodes on [−1, 1] and the Chebyshev → monomial map for degree 5.
        let nodes: Vec<f64> = (0..NCOEF).map(|k| ((2 * k + 1) as f64 * std::f64::consts::PI / (2 * NCOEF) as f64).cos()).collect();
        for i in 0..nint {
            let mid = (i as f64 + 0.5) * DT;
            let mut out = [0.0; 2 * NCOEF];
            for f in 0..2 {
                let vals: Vec<f64> = nodes
                    .iter()
                    .map(|&x| {
                        let (a, b) = e1_e2(mid + 0.5 * DT * x);
                        if f == 0 {
                            a
                        } else {
                            b
                        }
                    })
                    .collect();
                // Chebyshev coefficients c_j = (2/n) Σ_k f(x_k) T_j(x_k), c_0 halved.
                let mut cheb = [0.0; NCOEF];
                for j in 0..NCOEF {
                    let mut s = 0.0;
                    for k in 0..NCOEF {
                        let th = (2 * k + 1) as f64 * std::f64::consts::PI / (2 * NCOEF) as f64;
                        s += vals[k] * (j as f64 * th).cos();
                    }
                    cheb[j] = 2.0 * s / NCOEF as f64;
                }
                cheb[0] *= 0.5;
                // Monomial coefficients of Σ c_j T_j(u), T_j via the recurrence.
                let mut tprev = [0.0; NCOEF];
                let mut tcur = [0.0; NCOEF];
                tprev[0] = 1.0; // T0
                tcur[1] = 1.0; // T1
                let mut mono = [0.0; NCOEF];
                mono[0] += cheb[0];
                for c in 0..NCOEF {
                    mono[c] += cheb[1] * tcur[c];
                }
                for j in 2..NCOEF {
                    let mut tnext = [0.0; NCOEF];
                    for c in 0..NCOEF {
                        if c > 0 {
                            tnext[c] += 2.0 * tcur[c - 1];
                        }
                        tnext[c] -= tprev[c];
                    }
                    for c in 0..NCOEF {
                        mono[c] += cheb[j] * tnext[c];
                    }
                    tprev = tcur;
                    tcur = tnext;
                }
                out[f * NCOEF..(f + 1) * NCOEF].copy_from_slice(&mono);
            }
            coef.push(out);
        }
        ScreenTable { last: (coef.len() - 1) as f64, coef, t_max: nint as f64 * DT }
    }

    /// Upper end of the table.
    pub fn t_max(&self) -> f64 {
        self.t_max
    }

    /// The interval of t and the local variable u ∈ [−1, 1) on it.
    #[inline(always)]
    fn locate(&self, t: f64) -> (&[f64; 2 * NCOEF], f64) {
        let x = t * (1.0 / DT);
        // SAFETY: the clamped x is in [0, len − 1] for t ≥ 0 (a NaN t clamps to len − 1 as
        // well), so the truncation is in range and i ≤ len − 1. Unchecked, the conversion
        // and the table read vectorise (a saturating `as usize` ran lane by lane).
        let i = unsafe { x.min(self.last).to_int_unchecked::<i64>() } as usize;
        let u = 2.0 * (x - i as f64) - 1.0;
        (unsafe { self.coef.get_unchecked(i) }, u)
    }

    /// (E1(t), E2(t)) for 0 ≤ t < t_max.
    #[inline(always)]
    pub fn eval(&self, t: f64) -> (f64, f64) {
        let (c, u) = self.locate(t);
        let a = c[0] + u * (c[1] + u * (c[2] + u * (c[3] + u * (c[4] + u * c[5]))));
        let b = c[6] + u * (c[7] + u * (c[8] + u * (c[9] + u * (c[10] + u * c[11]))));
        (a, b)
    }

    /// E2(t) alone, with the bits of [`ScreenTable::eval`]'s second value.
    #[inline(always)]
    pub fn eval_e2(&self, t: f64) -> f64 {
        let (c, u) = self.locate(t);
        c[6] + u * (c[7] + u * (c[8] + u * (c[9] + u * (c[10] + u * c[11]))))
    }
}

/// Scratch of [`pair_sum`]: per pair r², q_i q_j, force factor and energy.
#[derive(Clone, Debug, Default)]
struct KernelScratch {
    r2: Vec<f64>,
    qq: Vec<f64>,
    fr: Vec<f64>,
    e: Vec<f64>,
}

/// The pairs of one charge i (charge `qi`), compacted to those within r_c: partner indices
/// `cj` and separations `cd` = [dx, dy, dz, r²]; `q_of(j)` gives q_j. Adds −F_ij to `fs[j]`
/// and returns (Σ_j F_ij, Σ_j U_ij), both without k_e; `a = [α, α², α³]`.
///
/// The kernel runs as its own pass over contiguous arrays (no stores to j), so that it
/// vectorises (table gathers, sqrt and division several pairs at a time); its operations are
/// those of the scalar expression in the same order, so the bits do not depend on the
/// vector width. The sums then run in pair order.
#[inline(always)]
fn pair_sum(table: &ScreenTable, a: [f64; 3], qi: f64, q_of: impl Fn(usize) -> f64, cj: &[usize], cd: &[[f64; 4]], k: &mut KernelScratch, fs: &mut [[f64; 3]]) -> ([f64; 3], f64) {
    let m = cj.len();
    if k.r2.len() < m {
        for v in [&mut k.r2, &mut k.qq, &mut k.fr, &mut k.e] {
            v.resize(m, 0.0);
        }
    }
    let (r2, qq, fr, e) = (&mut k.r2[..m], &mut k.qq[..m], &mut k.fr[..m], &mut k.e[..m]);
    for p in 0..m {
        r2[p] = cd[p][3];
        qq[p] = qi * q_of(cj[p]);
    }
    screened_kernel::<true>(table, a, r2, qq, fr, e);
    let mut fi = [0.0; 3];
    let mut energy = 0.0;
    for p in 0..m {
        let [dx, dy, dz, _] = cd[p];
        let (fx, fy, fz) = (fr[p] * dx, fr[p] * dy, fr[p] * dz);
        fi[0] += fx;
        fi[1] += fy;
        fi[2] += fz;
        energy += e[p];
        // SAFETY: the partner indices are < fs.len() (callers' invariant).
        let fj = unsafe { fs.get_unchecked_mut(cj[p]) };
        fj[0] -= fx;
        fj[1] -= fy;
        fj[2] -= fz;
    }
    (fi, energy)
}

/// The kernel pass: force factors `fr` = q_i q_j (1/r³ + α³ E2) and, with `ENERGY`, energies
/// `e` = q_i q_j (1/r − α E1) from `r2` and `qq` = q_i q_j (without, half the table is read:
/// runs need forces only). Not inlined: as a function of its own slices it vectorises
/// (inlined into the caller it did not).
#[inline(never)]
fn screened_kernel<const ENERGY: bool>(table: &ScreenTable, a: [f64; 3], r2: &[f64], qq: &[f64], fr: &mut [f64], e: &mut [f64]) {
    let m = r2.len();
    let (qq, fr, e) = (&qq[..m], &mut fr[..m], &mut e[..m]);
    for p in 0..m {
        let t = a[1] * r2[p];
        let rinv = 1.0 / r2[p].sqrt();
        if ENERGY {
            let (e1, e2) = table.eval(t);
            e[p] = qq[p] * (rinv - a[0] * e1);
            fr[p] = qq[p] * (rinv * rinv * rinv + a[2] * e2);
        } else {
            fr[p] = qq[p] * (rinv * rinv * rinv + a[2] * table.eval_e2(t));
        }
    }
}

/// Minimum-image separation x_i − x_j in x and y (periods `l`, reciprocals `inv`), plain in z.
#[inline(always)]
fn min_image(xi: &[f64; 3], xj: &[f64; 3], l: [f64; 2], inv: [f64; 2]) -> [f64; 3] {
    let mut dx = xi[0] - xj[0];
    dx -= l[0] * (dx * inv[0]).round_ties_even();
    let mut dy = xi[1] - xj[1];
    dy -= l[1] * (dy * inv[1]).round_ties_even();
    [dx, dy, xi[2] - xj[2]]
}

/// Whether some charge at `cart` has moved more than √`limit2` [m] from its `reference`
/// position (minimum image in x, y with box lengths `l`, inverses `inv`), less the common
/// displacement c: the centre of the displacements' bounding box (see the module docs).
fn moved_beyond(cart: &[[f64; 3]], reference: &[[f64; 3]], l: [f64; 2], inv: [f64; 2], limit2: f64) -> bool {
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for (p, r) in cart.iter().zip(reference) {
        let d = min_image(p, r, l, inv);
        for a in 0..3 {
            lo[a] = lo[a].min(d[a]);
            hi[a] = hi[a].max(d[a]);
        }
    }
    // f64::min/max pass a NaN over; below, a NaN displacement asks for a rebuild.
    let c = [0, 1, 2].map(|a| if lo[a] <= hi[a] { 0.5 * (lo[a] + hi[a]) } else { 0.0 });
    cart.iter().zip(reference).any(|(p, r)| {
        let d = min_image(p, r, l, inv);
        let e = [d[0] - c[0], d[1] - c[1], d[2] - c[2]];
        !(e[0] * e[0] + e[1] * e[1] + e[2] * e[2] <= limit2)
    })
}

/// Geometry of the short-range sum for one call.
pub struct PairGeometry {
    /// Whether axis d is periodic.
    pub periodic: [bool; 3],
    /// Lattice vectors for periodic axes (rows; unused rows for open axes) \[m\].
    pub a: [[f64; 3]; 3],
    /// Number of cells per axis.
    pub ncell: [usize; 3],
    /// Stencil half-width (in cells) per axis.
    pub reach: [i64; 3],
}

/// Cell-list scratch and the tabulated kernel, owned by the solver.
#[derive(Clone, Debug)]
pub struct RealSpace {
    alpha: f64,
    r_cut: f64,
    table: ScreenTable,
    cell_of: Vec<usize>,
    start: Vec<usize>,
    order: Vec<usize>,
    xs: Vec<[f64; 4]>,
    fs: Vec<[f64; 3]>,
    fill: Vec<usize>,
    cand_j: Vec<usize>,
    cand_d: Vec<[f64; 4]>,
    segs: Vec<(usize, usize, [f64; 3])>,
    list: PairList,
    kernel: KernelScratch,
    batch: PairBatch,
    /// The second worker's batch of the threaded slab pair sum.
    batch_upper: PairBatch,
    /// Workers for the pair-list build and the slab pair sum ([`RealSpace::set_pool`]).
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
}

/// The slab pair list: partners j > i within r_c (1 + SKIN) of each i at the last build
/// (original indices, ascending), and the positions then.
#[derive(Clone, Debug, Default)]
struct PairList {
    built: bool,
    lengths: [f64; 2],
    reference: Vec<[f64; 3]>,
    start: Vec<usize>,
    partner: Vec<u32>,
    /// Largest number of partners of one i.
    max_partners: usize,
    builds: usize,
    /// Build scratch: cell of each charge, charges by cell, one i's candidates, the lists
    /// in cell order and each i's (offset, count) in them.
    cell_of: Vec<usize>,
    cell_start: Vec<usize>,
    by_cell: Vec<u32>,
    /// Per worker of the build: its candidates and the lists it found.
    workers: Vec<BuildScratch>,
    /// Per charge: (worker, offset, count) of its list in that worker's `found`.
    span: Vec<(u32, u32, u32)>,
    /// Coordinates x, y, z in the order of `by_cell`.
    sorted: [Vec<f64>; 3],
}

/// One worker's scratch of [`PairList::build`].
#[derive(Clone, Debug, Default)]
struct BuildScratch {
    scratch: Vec<u32>,
    found: Vec<u32>,
    rows: Vec<usize>,
    runs: Vec<(usize, usize)>,
}

impl RealSpace {
    /// Tabulates the kernel for splitting `alpha` [1/m] and cutoff `r_cut` \[m\].
    pub fn new(alpha: f64, r_cut: f64) -> RealSpace {
        let table = ScreenTable::new(alpha * alpha * r_cut * r_cut);
        RealSpace { alpha, r_cut, table, cell_of: Vec::new(), start: Vec::new(), order: Vec::new(), xs: Vec::new(), fs: Vec::new(), fill: Vec::new(), cand_j: Vec::new(), cand_d: Vec::new(), segs: Vec::new(), list: PairList::default(), kernel: KernelScratch::default(), batch: PairBatch::default(), batch_upper: PairBatch::default(), pool: None }
    }

    /// Builds the slab pair list on the workers of `pool` (the same list whatever the
    /// thread count).
    pub fn set_pool(&mut self, pool: Option<std::sync::Arc<rayon::ThreadPool>>) {
        self.pool = pool;
    }

    /// Cells per axis and stencil reach for extent `w` (perpendicular width for periodic
    /// axes, occupied extent for open ones) \[m\].
    pub fn layout(&self, w: [f64; 3], periodic: [bool; 3]) -> ([usize; 3], [i64; 3]) {
        let mut n = [1usize; 3];
        let mut reach = [0i64; 3];
        for d in 0..3 {
            let nd = ((SUBDIVISION * w[d] / self.r_cut).floor() as usize).clamp(1, 64);
            n[d] = nd;
            let r = (self.r_cut * nd as f64 / w[d]).ceil() as i64;
            reach[d] = if periodic[d] { r.max(1) } else { r.min(nd as i64 - 1).max(0) };
            if !w[d].is_finite() || w[d] <= 0.0 {
                n[d] = 1;
                reach[d] = if periodic[d] { 1 } else { 0 };
            }
        }
        (n, reach)
    }

    /// Adds the real-space forces [N/k_e, i.e. C²/m²] into `forces` and returns the
    /// energy [C²/m] (both without the factor k_e).
    ///
    /// `cart` are the (wrapped) Cartesian positions, `cell_coord` the coordinates in [0, 1)
    /// used to bin particles along each axis.
    ///
    /// Without `energy` the slab pair-list path skips the energy and returns 0 (the general
    /// path always computes it).
    pub fn compute(&mut self, cart: &[[f64; 3]], cell_coord: &[[f64; 3]], q: &[f64], g: &PairGeometry, forces: &mut [[f64; 3]], energy: bool) -> f64 {
        if g.periodic == [true, true, false] && g.a[0][1] == 0.0 && g.a[1][0] == 0.0 {
            let (lx, ly) = (g.a[0][0], g.a[1][1]);
            if self.r_cut * (1.0 + SKIN) < 0.5 * lx.min(ly) {
                return if energy { self.compute_listed::<true>(cart, q, [lx, ly], forces) } else { self.compute_listed::<false>(cart, q, [lx, ly], forces) };
            }
        }
        self.list.built = false;
        self.compute_cells(cart, cell_coord, q, g, forces)
    }

    /// The general path (any periodicity and cell, any r_c): a cell list built in this call.
    pub(crate) fn compute_cells(&mut self, cart: &[[f64; 3]], cell_coord: &[[f64; 3]], q: &[f64], g: &PairGeometry, forces: &mut [[f64; 3]]) -> f64 {
        let n = cart.len();
        let nc = g.ncell;
        let ncells = nc[0] * nc[1] * nc[2];
        self.cell_of.resize(n, 0);
        self.start.clear();
        self.start.resize(ncells + 1, 0);
        for i in 0..n {
            let c = [0, 1, 2].map(|d| ((cell_coord[i][d] * nc[d] as f64) as usize).min(nc[d] - 1));
            let id = (c[2] * nc[1] + c[1]) * nc[0] + c[0];
            self.cell_of[i] = id;
            self.start[id + 1] += 1;
        }
        for c in 0..ncells {
            self.start[c + 1] += self.start[c];
        }
        self.order.resize(n, 0);
        self.xs.resize(n, [0.0; 4]);
        self.fs.clear();
        self.fs.resize(n, [0.0; 3]);
        // Counting sort (stable: deterministic order within a cell).
        self.fill.clear();
        self.fill.extend_from_slice(&self.start[..ncells]);
        for i in 0..n {
            let c = self.cell_of[i];
            let k = self.fill[c];
            self.fill[c] += 1;
            self.order[k] = i;
            self.xs[k] = [cart[i][0], cart[i][1], cart[i][2], q[i]];
        }
        let rc2 = self.r_cut * self.r_cut;
        let a2 = self.alpha * self.alpha;
        let a1 = self.alpha;
        let a3 = a1 * a2;
        let table = &self.table;
        let xs = &self.xs;
        let fs = &mut self.fs;
        let start = &self.start;
        let mut energy = 0.0;
        let cj = &mut self.cand_j;
        let cd = &mut self.cand_d;
        cj.resize(n, 0);
        cd.resize(n, [0.0; 4]);
        let segs = &mut self.segs;
        let kernel = &mut self.kernel;
        let [nx, ny, nz] = nc;
        let r = g.reach;
        // Half stencil by rows: rows (oz, oy) lexicographically positive take all ox in
        // [−r_x, r_x]; the row (0, 0) takes ox in [1, r_x]. Along x the cells of a row are
        // contiguous in the sorted order, so a row is one or a few contiguous j ranges
        // (segments, each with its lattice shift). For each particle i of a cell, the
        // candidates of all its segments are compacted branch-free into one list of pairs
        // within r_c, then the kernel runs once over that list (~30 pairs).
        for cz in 0..nz {
            for cy in 0..ny {
                for cx in 0..nx {
                    let c = (cz * ny + cy) * nx + cx;
                    let (s0, s1) = (start[c], start[c + 1]);
                    if s0 == s1 {
                        continue;
                    }
                    segs.clear();
                    for oz in 0..=r[2] {
                        let vz = cz as i64 + oz;
                        let (tz, sz) = if g.periodic[2] {
                            (vz.rem_euclid(nz as i64) as usize, vz.div_euclid(nz as i64))
                        } else if vz >= nz as i64 {
                            continue;
                        } else {
                            (vz as usize, 0)
                        };
                        let oy_lo = if oz == 0 { 0 } else { -r[1] };
                        for oy in oy_lo..=r[1] {
                            let vy = cy as i64 + oy;
                            let (ty, sy) = if g.periodic[1] {
                                (vy.rem_euclid(ny as i64) as usize, vy.div_euclid(ny as i64))
                            } else if vy < 0 || vy >= ny as i64 {
                                continue;
                            } else {
                                (vy as usize, 0)
                            };
                            let ox_lo = if oz == 0 && oy == 0 { 1 } else { -r[0] };
                            let row = (tz * ny + ty) * nx;
                            let mut base = [0.0; 3];
                            for k in 0..3 {
                                base[k] = sy as f64 * g.a[1][k] + sz as f64 * g.a[2][k];
                            }
                            let (mut v, v_hi) = (cx as i64 + ox_lo, cx as i64 + r[0]);
                            if !g.periodic[0] {
                                v = v.max(0);
                            }
                            let v_hi = if g.periodic[0] { v_hi } else { v_hi.min(nx as i64 - 1) };
                            while v <= v_hi {
                                let sx = v.div_euclid(nx as i64);
                                let seg_end = v_hi.min((sx + 1) * nx as i64 - 1);
                                let (t_lo, t_hi) = ((v - sx * nx as i64) as usize, (seg_end - sx * nx as i64) as usize);
                                let (j0, j1) = (start[row + t_lo], start[row + t_hi + 1]);
                                if j0 < j1 {
                                    let mut sh = base;
                                    for k in 0..3 {
                                        sh[k] += sx as f64 * g.a[0][k];
                                    }
                                    segs.push((j0, j1, sh));
                                }
                                v = seg_end + 1;
                            }
                        }
                    }
                    // Room for every candidate of a particle of this cell (several images of a
                    // cell may be in range in small periodic boxes).
                    let total = (s1 - s0) + segs.iter().map(|s| s.1 - s.0).sum::<usize>();
                    if cj.len() < total {
                        cj.resize(total, 0);
                        cd.resize(total, [0.0; 4]);
                    }
                    for i in s0..s1 {
                        let xi = xs[i];
                        let mut m = 0;
                        // SAFETY (all unchecked accesses below): j < n = xs.len() = fs.len();
                        // m is at most the number of candidates seen before, < total <=
                        // cj.len() = cd.len() when written.
                        let mut compact = |js: std::ops::Range<usize>, sh: [f64; 3], m: &mut usize| {
                            let (x0, y0, z0) = (xi[0] - sh[0], xi[1] - sh[1], xi[2] - sh[2]);
                            for j in js {
                                let xj = unsafe { xs.get_unchecked(j) };
                                let dx = x0 - xj[0];
                                let dy = y0 - xj[1];
                                let dz = z0 - xj[2];
                                let r2 = dx * dx + dy * dy + dz * dz;
                                unsafe {
                                    *cj.get_unchecked_mut(*m) = j;
                                    *cd.get_unchecked_mut(*m) = [dx, dy, dz, r2];
                                }
                                *m += (r2 < rc2) as usize;
                            }
                        };
                        compact((i + 1)..s1, [0.0; 3], &mut m);
                        for &(j0, j1, sh) in segs.iter() {
                            compact(j0..j1, sh, &mut m);
                        }
                        let (fi, e) = pair_sum(table, [a1, a2, a3], xi[3], |j| xs[j][3], &cj[..m], &cd[..m], kernel, fs);
                        let f = &mut fs[i];
                        f[0] += fi[0];
                        f[1] += fi[1];
                        f[2] += fi[2];
                        energy += e;
                    }
                }
            }
        }
        for k in 0..n {
            let i = self.order[k];
            for d in 0..3 {
                forces[i][d] += fs[k][d];
            }
        }
        energy
    }

    /// Drops the pair list, so that the next evaluation builds it afresh: for charges that
    /// were reordered (the list holds their indices, and its displacement test alone could
    /// miss a swap of two close charges).
    pub fn forget_pairs(&mut self) {
        self.list.built = false;
    }

    /// Number of pair-list builds so far (slab path).
    pub fn list_builds(&self) -> usize {
        self.list.builds
    }

    /// The slab path: the pair list (rebuilt when needed), then the pairs within r_c.
    fn compute_listed<const ENERGY: bool>(&mut self, cart: &[[f64; 3]], q: &[f64], l: [f64; 2], forces: &mut [[f64; 3]]) -> f64 {
        let n = cart.len();
        let half_skin2 = (0.5 * SKIN * self.r_cut).powi(2);
        let inv = [1.0 / l[0], 1.0 / l[1]];
        let list = &mut self.list;
        let same_frame = list.built && list.reference.len() == n && list.lengths == l;
        if !same_frame || moved_beyond(cart, &list.reference, l, inv, half_skin2) {
            list.build(cart, l, self.r_cut * (1.0 + SKIN), self.pool.as_deref());
        }
        let rc2 = self.r_cut * self.r_cut;
        let a = [self.alpha, self.alpha * self.alpha, self.alpha.powi(3)];
        let (list, table) = (&self.list, &self.table);
        let pairs = PairSum { list, cart, q, l, inv, rc2, table, a };
        match self.pool.as_deref() {
            // Forces only, on two workers. Charge x receives −f_ix from the rows i < x, in
            // increasing i, then its own row's sum: the lower worker takes the rows below
            // `mid` (half the pairs) and writes only below it; the upper worker first applies
            // to its charges the −f_ix of the rows below `mid` (recomputing those pair forces:
            // the same arithmetic, the same bits), then takes its own rows. Each charge's sum
            // is formed term by term as on one thread. With the particles sorted in space
            // the pairs across `mid` are few.
            Some(pool) if !ENERGY && pool.current_num_threads() > 1 => {
                let total = list.start[n];
                let mid = list.start[..n].partition_point(|&s| s < total / 2);
                let (lower, upper) = forces.split_at_mut(mid);
                let (batch, batch_upper) = (&mut self.batch, &mut self.batch_upper);
                pool.install(|| {
                    rayon::join(
                        || pairs.sum::<false, true>(batch, 0..mid, 0, lower, 0),
                        || {
                            pairs.sum::<false, false>(batch_upper, 0..mid, mid as u32, upper, mid);
                            pairs.sum::<false, true>(batch_upper, mid..n, 0, upper, mid)
                        },
                    )
                });
                0.0
            }
            _ => pairs.sum::<ENERGY, true>(&mut self.batch, 0..n, 0, forces, 0),
        }
    }
}

/// What the slab pair sum reads: the pair list, the charges' positions (n, 3) [m] and
/// charges (n,) [C], the periods `l` [m] and their reciprocals, r_c² [m²], the kernel table
/// and α, α², α³.
struct PairSum<'a> {
    list: &'a PairList,
    cart: &'a [[f64; 3]],
    q: &'a [f64],
    l: [f64; 2],
    inv: [f64; 2],
    rc2: f64,
    table: &'a ScreenTable,
    a: [f64; 3],
}

impl PairSum<'_> {
    /// The pairs of the rows `rows` whose partner is at least `from`, into `forces`, which
    /// holds the charges `base..base + forces.len()`: each −f_ij to its j if j is there, and
    /// with `OWN` each row's sum to its i (which must be there). Returns Σ U_ij with `ENERGY`
    /// (0 otherwise).
    fn sum<const ENERGY: bool, const OWN: bool>(&self, batch: &mut PairBatch, rows: std::ops::Range<usize>, from: u32, forces: &mut [[f64; 3]], base: usize) -> f64 {
        let list = self.list;
        batch.reserve(BATCH + list.max_partners + LANES);
        let mut energy = 0.0;
        let mut m = 0;
        for i in rows {
            let mut partners = &list.partner[list.start[i]..list.start[i + 1]];
            if from > 0 {
                // Each row's partners ascend.
                partners = &partners[partners.partition_point(|&j| j < from)..];
            }
            if !OWN && partners.is_empty() {
                continue;
            }
            // SAFETY: the partners are < n (built from these positions); m ≤ BATCH − 1 and
            // the batch holds BATCH + max_partners + LANES pairs (reserved above).
            m = unsafe { compact(batch, m, self.cart[i], self.q[i], partners, self.cart, self.q, self.l, self.inv, self.rc2) };
            batch.ends.push((i, m));
            if m >= BATCH {
                energy += batch.flush::<ENERGY, OWN>(self.table, self.a, m, forces, base);
                m = 0;
            }
        }
        if !batch.ends.is_empty() {
            energy += batch.flush::<ENERGY, OWN>(self.table, self.a, m, forces, base);
        }
        energy
    }
}

/// Appends to `batch`, from slot `m` on, the partners j of one charge (position `xi`, charge
/// `qi`) within r_c (r² < `rc2`; minimum image in x, y with periods `l`, reciprocals `inv`)
/// and returns the new fill. Branch-free: every candidate is written, and the fill advances
/// only for those kept. Eight candidates at a time where the build targets AVX-512
/// ([`simd::compact`]), four with AVX2 ([`avx2::compact`]), otherwise [`compact_scalar`]; all
/// give the same bits.
///
/// # Safety
/// Every partner < `cart.len()` = `q.len()`; the batch holds at least m + partners.len() +
/// [`LANES`] pairs.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn compact(batch: &mut PairBatch, m: usize, xi: [f64; 3], qi: f64, partners: &[u32], cart: &[[f64; 3]], q: &[f64], l: [f64; 2], inv: [f64; 2], rc2: f64) -> usize {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx512f", target_feature = "avx512vl"))]
    return simd::compact(batch, m, xi, qi, partners, cart, q, l, inv, rc2);
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2", not(all(target_arch = "x86_64", target_feature = "avx512f", target_feature = "avx512vl"))))]
    return avx2::compact(batch, m, xi, qi, partners, cart, q, l, inv, rc2);
    #[cfg(not(any(all(target_arch = "x86_64", target_feature = "avx512f", target_feature = "avx512vl"), all(target_arch = "x86_64", target_feature = "avx2", not(all(target_arch = "x86_64", target_feature = "avx512f", target_feature = "avx512vl"))))))]
    return compact_scalar(batch, m, xi, qi, partners, cart, q, l, inv, rc2);
}

/// The scalar form of [`compact`].
///
/// # Safety
/// As for [`compact`].
#[allow(clippy::too_many_arguments)]
#[cfg_attr(all(target_arch = "x86_64", target_feature = "avx512f", target_feature = "avx512vl"), allow(dead_code))]
#[inline(always)]
unsafe fn compact_scalar(batch: &mut PairBatch, mut m: usize, xi: [f64; 3], qi: f64, partners: &[u32], cart: &[[f64; 3]], q: &[f64], l: [f64; 2], inv: [f64; 2], rc2: f64) -> usize {
    for &j in partners {
        let d = min_image(&xi, cart.get_unchecked(j as usize), l, inv);
        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        batch.put(m, j, d, r2, qi * q.get_unchecked(j as usize));
        m += (r2 < rc2) as usize;
    }
    m
}

/// Writes to `out` from slot `k` on the candidates j of `js` with j > `i` within `reach2`
/// (r² of the minimum image from `xi`; the candidates' coordinates in `x`, `y`, `z`, in the
/// order of `js`) and returns the new fill (the pair-list build). Eight at a time where the
/// build targets AVX-512 ([`simd::near_partners`]), four with AVX2 ([`avx2::near_partners`]),
/// else [`near_partners_scalar`].
///
/// # Safety
/// `x`, `y`, `z` as long as `js`; `out` holds at least k + js.len() + [`LANES`] slots.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn near_partners(out: &mut [u32], k: usize, i: u32, xi: [f64; 3], js: &[u32], x: &[f64], y: &[f64], z: &[f64], l: [f64; 2], inv: [f64; 2], reach2: f64) -> usize {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx512f", target_feature = "avx512vl"))]
    return simd::near_partners(out, k, i, xi, js, x, y, z, l, inv, reach2);
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2", not(all(target_arch = "x86_64", target_feature = "avx512f", target_feature = "avx512vl"))))]
    return avx2::near_partners(out, k, i, xi, js, x, y, z, l, inv, reach2);
    #[cfg(not(any(all(target_arch = "x86_64", target_feature = "avx512f", target_feature = "avx512vl"), all(target_arch = "x86_64", target_feature = "avx2", not(all(target_arch = "x86_64", target_feature = "avx512f", target_feature = "avx512vl"))))))]
    return near_partners_scalar(out, k, i, xi, js, x, y, z, l, inv, reach2);
}

/// The scalar form of [`near_partners`].
///
/// # Safety
/// As for [`near_partners`].
#[allow(clippy::too_many_arguments)]
#[cfg_attr(all(target_arch = "x86_64", target_feature = "avx512f", target_feature = "avx512vl"), allow(dead_code))]
#[inline(always)]
unsafe fn near_partners_scalar(out: &mut [u32], mut k: usize, i: u32, xi: [f64; 3], js: &[u32], x: &[f64], y: &[f64], z: &[f64], l: [f64; 2], inv: [f64; 2], reach2: f64) -> usize {
    for (c, &j) in js.iter().enumerate() {
        let d = min_image(&xi, &[*x.get_unchecked(c), *y.get_unchecked(c), *z.get_unchecked(c)], l, inv);
        // `&`, not `&&`: j > i is a coin toss, and a branch on it mispredicted.
        let keep = (j > i) & (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < reach2);
        *out.get_unchecked_mut(k) = j;
        k += keep as usize;
    }
    k
}

/// The AVX-512 forms of [`compact`] and [`near_partners`]: eight candidates at a time, positions
/// gathered, the operations of [`min_image`] and r² in the same order (round to nearest
/// even, as `round_ties_even`), so that they give the bits of the scalar forms; the kept
/// lanes are packed with a compress and stored whole (the [`LANES`] spare slots take the
/// overhang).
#[cfg(all(target_arch = "x86_64", target_feature = "avx512f", target_feature = "avx512vl"))]
mod simd {
    use super::{PairBatch, LANES};
    use std::arch::x86_64::*;

    /// Broadcast constants of one charge i's minimum-image separations.
    struct From {
        base: *const f64,
        x: [__m512d; 3],
        l: [__m512d; 2],
        inv: [__m512d; 2],
    }

    impl From {
        #[inline(always)]
        unsafe fn new(cart: &[[f64; 3]], xi: [f64; 3], l: [f64; 2], inv: [f64; 2]) -> From {
            From { base: cart.as_ptr() as *const f64, x: xi.map(|v| _mm512_set1_pd(v)), l: l.map(|v| _mm512_set1_pd(v)), inv: inv.map(|v| _mm512_set1_pd(v)) }
        }

        /// Lanes of `js[k..]` (at most eight; `lanes` marks the valid ones, the others read
        /// index 0), their indices, separations and r².
        #[inline(always)]
        unsafe fn load(&self, js: &[u32], k: usize) -> (__mmask8, __m256i, [__m512d; 3], __m512d) {
            const NEAREST: i32 = _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC;
            let rest = js.len() - k;
            let lanes: __mmask8 = if rest >= LANES { 0xff } else { (1u8 << rest) - 1 };
            let idx = _mm256_maskz_loadu_epi32(lanes, js.as_ptr().add(k) as *const i32);
            let off = _mm256_mullo_epi32(idx, _mm256_set1_epi32(3));
            let dx = _mm512_sub_pd(self.x[0], _mm512_i32gather_pd::<8>(off, self.base));
            let dx = _mm512_sub_pd(dx, _mm512_mul_pd(self.l[0], _mm512_roundscale_pd::<NEAREST>(_mm512_mul_pd(dx, self.inv[0]))));
            let dy = _mm512_sub_pd(self.x[1], _mm512_i32gather_pd::<8>(off, self.base.add(1)));
            let dy = _mm512_sub_pd(dy, _mm512_mul_pd(self.l[1], _mm512_roundscale_pd::<NEAREST>(_mm512_mul_pd(dy, self.inv[1]))));
            let dz = _mm512_sub_pd(self.x[2], _mm512_i32gather_pd::<8>(off, self.base.add(2)));
            let r2 = _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)), _mm512_mul_pd(dz, dz));
            (lanes, idx, [dx, dy, dz], r2)
        }
    }

    /// See [`super::compact`].
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(super) unsafe fn compact(batch: &mut PairBatch, mut m: usize, xi: [f64; 3], qi: f64, partners: &[u32], cart: &[[f64; 3]], q: &[f64], l: [f64; 2], inv: [f64; 2], rc2: f64) -> usize {
        let from = From::new(cart, xi, l, inv);
        let (vq, vrc2) = (_mm512_set1_pd(qi), _mm512_set1_pd(rc2));
        let mut k = 0;
        while k < partners.len() {
            let (lanes, idx, [dx, dy, dz], r2) = from.load(partners, k);
            let keep = _mm512_mask_cmp_pd_mask::<_CMP_LT_OQ>(lanes, r2, vrc2);
            let qq = _mm512_mul_pd(vq, _mm512_i32gather_pd::<8>(idx, q.as_ptr()));
            _mm256_storeu_si256(batch.j.as_mut_ptr().add(m) as *mut __m256i, _mm256_maskz_compress_epi32(keep, idx));
            _mm512_storeu_pd(batch.d[0].as_mut_ptr().add(m), _mm512_maskz_compress_pd(keep, dx));
            _mm512_storeu_pd(batch.d[1].as_mut_ptr().add(m), _mm512_maskz_compress_pd(keep, dy));
            _mm512_storeu_pd(batch.d[2].as_mut_ptr().add(m), _mm512_maskz_compress_pd(keep, dz));
            _mm512_storeu_pd(batch.r2.as_mut_ptr().add(m), _mm512_maskz_compress_pd(keep, r2));
            _mm512_storeu_pd(batch.qq.as_mut_ptr().add(m), _mm512_maskz_compress_pd(keep, qq));
            m += keep.count_ones() as usize;
            k += LANES;
        }
        m
    }

    /// See [`super::near_partners`]: contiguous coordinates, so plain (masked) loads.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(super) unsafe fn near_partners(out: &mut [u32], mut k: usize, i: u32, xi: [f64; 3], js: &[u32], x: &[f64], y: &[f64], z: &[f64], l: [f64; 2], inv: [f64; 2], reach2: f64) -> usize {
        const NEAREST: i32 = _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC;
        let (x0, y0, z0) = (_mm512_set1_pd(xi[0]), _mm512_set1_pd(xi[1]), _mm512_set1_pd(xi[2]));
        let (lx, ly, ix, iy) = (_mm512_set1_pd(l[0]), _mm512_set1_pd(l[1]), _mm512_set1_pd(inv[0]), _mm512_set1_pd(inv[1]));
        let (vi, vr2) = (_mm256_set1_epi32(i as i32), _mm512_set1_pd(reach2));
        let mut c = 0;
        while c < js.len() {
            let rest = js.len() - c;
            let lanes: __mmask8 = if rest >= LANES { 0xff } else { (1u8 << rest) - 1 };
            let idx = _mm256_maskz_loadu_epi32(lanes, js.as_ptr().add(c) as *const i32);
            let dx = _mm512_sub_pd(x0, _mm512_maskz_loadu_pd(lanes, x.as_ptr().add(c)));
            let dx = _mm512_sub_pd(dx, _mm512_mul_pd(lx, _mm512_roundscale_pd::<NEAREST>(_mm512_mul_pd(dx, ix))));
            let dy = _mm512_sub_pd(y0, _mm512_maskz_loadu_pd(lanes, y.as_ptr().add(c)));
            let dy = _mm512_sub_pd(dy, _mm512_mul_pd(ly, _mm512_roundscale_pd::<NEAREST>(_mm512_mul_pd(dy, iy))));
            let dz = _mm512_sub_pd(z0, _mm512_maskz_loadu_pd(lanes, z.as_ptr().add(c)));
            let r2 = _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)), _mm512_mul_pd(dz, dz));
            let keep = _mm256_mask_cmpgt_epu32_mask(lanes, idx, vi) & _mm512_cmp_pd_mask::<_CMP_LT_OQ>(r2, vr2);
            _mm256_storeu_si256(out.as_mut_ptr().add(k) as *mut __m256i, _mm256_maskz_compress_epi32(keep, idx));
            k += keep.count_ones() as usize;
            c += LANES;
        }
        k
    }
}

/// The AVX2 forms of [`compact`] and [`near_partners`] (AVX2 without AVX-512, as on AMD Zen 1–3 and
/// many Intel CPUs): four candidates at a time, the operations of [`min_image`] and r² in the
/// same order as the scalar forms, so the same bits. AVX2 has no compress: the kept lanes are
/// packed by a shuffle looked up from the 4-bit keep mask, and stored whole (the batch's
/// [`LANES`] spare slots take the overhang); the last 0–3 candidates go to the scalar form.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2", not(all(target_arch = "x86_64", target_feature = "avx512f", target_feature = "avx512vl"))))]
mod avx2 {
    use super::PairBatch;
    use crate::simd::{pack32, pack64};
    use std::arch::x86_64::*;

    const W: usize = 4;
    const NEAREST: i32 = _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC;

    /// x_i − x_j wrapped to the nearest image (period `l`, reciprocal `inv`), as [`super::min_image`].
    #[inline(always)]
    unsafe fn wrap(d: __m256d, l: __m256d, inv: __m256d) -> __m256d {
        _mm256_sub_pd(d, _mm256_mul_pd(l, _mm256_round_pd::<NEAREST>(_mm256_mul_pd(d, inv))))
    }

    /// (dx² + dy²) + dz², in the scalar order.
    #[inline(always)]
    unsafe fn norm2(dx: __m256d, dy: __m256d, dz: __m256d) -> __m256d {
        _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)), _mm256_mul_pd(dz, dz))
    }

    /// See [`super::compact`].
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(super) unsafe fn compact(batch: &mut PairBatch, mut m: usize, xi: [f64; 3], qi: f64, partners: &[u32], cart: &[[f64; 3]], q: &[f64], l: [f64; 2], inv: [f64; 2], rc2: f64) -> usize {
        let [x0, y0, z0] = xi.map(|v| _mm256_set1_pd(v));
        let (lx, ly, ix, iy) = (_mm256_set1_pd(l[0]), _mm256_set1_pd(l[1]), _mm256_set1_pd(inv[0]), _mm256_set1_pd(inv[1]));
        let (vq, vrc2) = (_mm256_set1_pd(qi), _mm256_set1_pd(rc2));
        let mut k = 0;
        while k + W <= partners.len() {
            let idx = _mm_loadu_si128(partners.as_ptr().add(k) as *const __m128i);
            // Element loads, not vgatherdpd: microcoded and slower on Zen 2 and 3.
            let js = [0, 1, 2, 3].map(|c| *partners.get_unchecked(k + c) as usize);
            let p = js.map(|j| *cart.get_unchecked(j));
            let lane = |a: usize| _mm256_set_pd(p[3][a], p[2][a], p[1][a], p[0][a]);
            let dx = wrap(_mm256_sub_pd(x0, lane(0)), lx, ix);
            let dy = wrap(_mm256_sub_pd(y0, lane(1)), ly, iy);
            let dz = _mm256_sub_pd(z0, lane(2));
            let r2 = norm2(dx, dy, dz);
            let keep = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(r2, vrc2)) as usize;
            let qj = js.map(|j| *q.get_unchecked(j));
            let qq = _mm256_mul_pd(vq, _mm256_set_pd(qj[3], qj[2], qj[1], qj[0]));
            _mm_storeu_si128(batch.j.as_mut_ptr().add(m) as *mut __m128i, pack32(idx, keep));
            _mm256_storeu_pd(batch.d[0].as_mut_ptr().add(m), pack64(dx, keep));
            _mm256_storeu_pd(batch.d[1].as_mut_ptr().add(m), pack64(dy, keep));
            _mm256_storeu_pd(batch.d[2].as_mut_ptr().add(m), pack64(dz, keep));
            _mm256_storeu_pd(batch.r2.as_mut_ptr().add(m), pack64(r2, keep));
            _mm256_storeu_pd(batch.qq.as_mut_ptr().add(m), pack64(qq, keep));
            m += keep.count_ones() as usize;
            k += W;
        }
        super::compact_scalar(batch, m, xi, qi, &partners[k..], cart, q, l, inv, rc2)
    }

    /// See [`super::near_partners`]: contiguous coordinates, so plain loads.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(super) unsafe fn near_partners(out: &mut [u32], mut k: usize, i: u32, xi: [f64; 3], js: &[u32], x: &[f64], y: &[f64], z: &[f64], l: [f64; 2], inv: [f64; 2], reach2: f64) -> usize {
        let [x0, y0, z0] = xi.map(|v| _mm256_set1_pd(v));
        let (lx, ly, ix, iy) = (_mm256_set1_pd(l[0]), _mm256_set1_pd(l[1]), _mm256_set1_pd(inv[0]), _mm256_set1_pd(inv[1]));
        let vr2 = _mm256_set1_pd(reach2);
        // j > i unsigned, as a signed compare of both with the sign bit flipped.
        let flip = _mm_set1_epi32(i32::MIN);
        let vi = _mm_xor_si128(_mm_set1_epi32(i as i32), flip);
        let mut c = 0;
        while c + W <= js.len() {
            let idx = _mm_loadu_si128(js.as_ptr().add(c) as *const __m128i);
            let dx = wrap(_mm256_sub_pd(x0, _mm256_loadu_pd(x.as_ptr().add(c))), lx, ix);
            let dy = wrap(_mm256_sub_pd(y0, _mm256_loadu_pd(y.as_ptr().add(c))), ly, iy);
            let dz = _mm256_sub_pd(z0, _mm256_loadu_pd(z.as_ptr().add(c)));
            let near = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(norm2(dx, dy, dz), vr2));
            let after = _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpgt_epi32(_mm_xor_si128(idx, flip), vi)));
            let keep = (near & after) as usize;
            _mm_storeu_si128(out.as_mut_ptr().add(k) as *mut __m128i, pack32(idx, keep));
            k += keep.count_ones() as usize;
            c += W;
        }
        super::near_partners_scalar(out, k, i, xi, &js[c..], &x[c..], &y[c..], &z[c..], l, inv, reach2)
    }
}

/// Candidates per step of the vector [`compact`], and the batch's spare slots.
const LANES: usize = 8;

/// Pairs of the slab path within r_c for a run of consecutive charges i, held as separate
/// arrays so that the kernel runs over a few hundred pairs in one vector loop, not over one
/// charge's ~30.
const BATCH: usize = 256;

/// The batch: partner j, separation, r², q_i q_j per pair; `ends` = (i, end of i's pairs).
#[derive(Clone, Debug, Default)]
struct PairBatch {
    j: Vec<u32>,
    d: [Vec<f64>; 3],
    r2: Vec<f64>,
    qq: Vec<f64>,
    fr: Vec<f64>,
    e: Vec<f64>,
    ends: Vec<(usize, usize)>,
}

impl PairBatch {
    fn reserve(&mut self, len: usize) {
        if self.j.len() < len {
            self.j.resize(len, 0);
            let [dx, dy, dz] = &mut self.d;
            for v in [dx, dy, dz, &mut self.r2, &mut self.qq, &mut self.fr, &mut self.e] {
                v.resize(len, 0.0);
            }
        }
    }

    /// Writes pair slot `m` (kept if the caller then advances m).
    ///
    /// # Safety
    /// `m` < the reserved length.
    #[inline(always)]
    unsafe fn put(&mut self, m: usize, j: u32, d: [f64; 3], r2: f64, qq: f64) {
        *self.j.get_unchecked_mut(m) = j;
        *self.d[0].get_unchecked_mut(m) = d[0];
        *self.d[1].get_unchecked_mut(m) = d[1];
        *self.d[2].get_unchecked_mut(m) = d[2];
        *self.r2.get_unchecked_mut(m) = r2;
        *self.qq.get_unchecked_mut(m) = qq;
    }

    /// Runs the kernel on the first `m` pairs, adds F_ij to i and −F_ij to j (in pair order,
    /// each i's sum first formed on its own as in [`pair_sum`]) and returns Σ U_ij; empties
    /// the batch. `forces` holds the charges `base..base + forces.len()`: a j outside gets
    /// nothing, and without `OWN` neither does any i (the upper worker's pass over the lower
    /// rows, [`PairSum::sum`]).
    fn flush<const ENERGY: bool, const OWN: bool>(&mut self, table: &ScreenTable, a: [f64; 3], m: usize, forces: &mut [[f64; 3]], base: usize) -> f64 {
        screened_kernel::<ENERGY>(table, a, &self.r2[..m], &self.qq[..m], &mut self.fr[..m], &mut self.e[..m]);
        let (j, [dx, dy, dz], fr, e) = (&self.j[..m], &self.d, &self.fr[..m], &self.e[..m]);
        let (dx, dy, dz) = (&dx[..m], &dy[..m], &dz[..m]);
        let len = forces.len();
        let mut energy = 0.0;
        let mut p = 0;
        for &(i, end) in &self.ends {
            let mut fi = [0.0; 3];
            let mut ei = 0.0;
            while p < end {
                let (fx, fy, fz) = (fr[p] * dx[p], fr[p] * dy[p], fr[p] * dz[p]);
                fi[0] += fx;
                fi[1] += fy;
                fi[2] += fz;
                if ENERGY {
                    ei += e[p];
                }
                // Wrapping offset: one compare for base ≤ j < base + len.
                let oj = (j[p] as usize).wrapping_sub(base);
                if oj < len {
                    // SAFETY: checked just above.
                    let fj = unsafe { forces.get_unchecked_mut(oj) };
                    fj[0] -= fx;
                    fj[1] -= fy;
                    fj[2] -= fz;
                }
                p += 1;
            }
            if OWN {
                let f = &mut forces[i - base];
                f[0] += fi[0];
                f[1] += fi[1];
                f[2] += fi[2];
            }
            energy += ei;
        }
        self.ends.clear();
        energy
    }
}

/// Charges per task when the pair lists are put in charge order.
const COPY_CHUNK: usize = 4096;

/// The 5 × 5 × 5 cell stencil of cell (cx, cy, cz) as runs of charges in `by_cell` order
/// (`cell_start` the cells' first charges; cells `nc`, x and y periodic, z open): the cells
/// of a row (fixed y, z) are contiguous in x, so the five x cells of each of the ≤ 25 rows
/// are one or two ranges.
fn stencil_runs(cell_start: &[usize], nc: [usize; 3], cx: i64, cy: usize, cz: usize, rows: &mut Vec<usize>, runs: &mut Vec<(usize, usize)>) {
    // Distinct rows (fewer than five cells on an axis would visit one twice).
    rows.clear();
    for oz in -2i64..=2 {
        let z = cz as i64 + oz;
        if z < 0 || z >= nc[2] as i64 {
            continue;
        }
        for oy in -2i64..=2 {
            let y = (cy as i64 + oy).rem_euclid(nc[1] as i64) as usize;
            rows.push(z as usize * nc[1] + y);
        }
    }
    // Rows repeat only along a y axis of fewer than five cells (z is open).
    if nc[1] < 5 {
        rows.sort_unstable();
        rows.dedup();
    }
    let nx = nc[0] as i64;
    // The x cells [cx − 2, cx + 2], wrapped: the whole row, or one or two ranges.
    let xs: [(i64, i64); 2] = if nx <= 5 {
        [(0, nx - 1), (0, -1)]
    } else if cx < 2 {
        [(0, cx + 2), (nx + cx - 2, nx - 1)]
    } else if cx + 2 >= nx {
        [(cx - 2, nx - 1), (0, cx + 2 - nx)]
    } else {
        [(cx - 2, cx + 2), (0, -1)]
    };
    runs.clear();
    for &r in rows.iter() {
        for &(lo, hi) in &xs {
            if lo <= hi {
                runs.push((cell_start[r * nc[0] + lo as usize], cell_start[r * nc[0] + hi as usize + 1]));
            }
        }
    }
}

impl PairList {
    /// Partners j > i within `reach` [m] (minimum image in x, y; `reach` < min(L)/2), each
    /// i's ascending, from a cell list with cells at least `reach`/2 wide (a 5 × 5 × 5
    /// stencil: ~2.6× fewer candidates than 3 × 3 × 3 cells `reach` wide). Charges are taken
    /// cell by cell (their candidates stay in cache), and the lists are then put in i order.
    /// Cells are split between the workers of `pool` in runs of about equal charge counts;
    /// each charge's list does not depend on who found it.
    fn build(&mut self, cart: &[[f64; 3]], l: [f64; 2], reach: f64, pool: Option<&rayon::ThreadPool>) {
        let n = cart.len();
        let zmin = cart.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
        let zmax = cart.iter().map(|p| p[2]).fold(f64::NEG_INFINITY, f64::max);
        let h = (zmax - zmin).max(0.0);
        let w = 0.5 * reach;
        let nc = [((l[0] / w).floor() as usize).clamp(1, 256), ((l[1] / w).floor() as usize).clamp(1, 256), ((h / w).floor() as usize).clamp(1, 256)];
        let ncells = nc[0] * nc[1] * nc[2];
        let cell = |p: &[f64; 3]| {
            let sx = (p[0] / l[0]).rem_euclid(1.0);
            let sy = (p[1] / l[1]).rem_euclid(1.0);
            let sz = if h > 0.0 { (p[2] - zmin) / h } else { 0.0 };
            [((sx * nc[0] as f64) as usize).min(nc[0] - 1), ((sy * nc[1] as f64) as usize).min(nc[1] - 1), ((sz * nc[2] as f64) as usize).min(nc[2] - 1)]
        };
        self.cell_of.clear();
        self.cell_start.clear();
        self.cell_start.resize(ncells + 1, 0);
        for p in cart {
            let c = cell(p);
            let id = (c[2] * nc[1] + c[1]) * nc[0] + c[0];
            self.cell_of.push(id);
            self.cell_start[id + 1] += 1;
        }
        for c in 0..ncells {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.by_cell.clear();
        self.by_cell.resize(n, 0);
        let mut fill = self.cell_start[..ncells].to_vec();
        for (i, &c) in self.cell_of.iter().enumerate() {
            self.by_cell[fill[c]] = i as u32;
            fill[c] += 1;
        }
        for (d, v) in self.sorted.iter_mut().enumerate() {
            v.clear();
            v.extend(self.by_cell.iter().map(|&i| cart[i as usize][d]));
        }
        assert!(n < u32::MAX as usize, "fewer than 2^32 charges");
        let r2max = reach * reach;
        let inv = [1.0 / l[0], 1.0 / l[1]];
        self.span.clear();
        self.span.resize(n, (0, 0, 0));
        let workers = pool.map_or(1, |p| p.current_num_threads().max(1));
        if self.workers.len() < workers {
            self.workers.resize_with(workers, BuildScratch::default);
        }
        let (cell_start, by_cell) = (&self.cell_start[..], &self.by_cell[..]);
        let (sx, sy, sz) = (&self.sorted[0][..], &self.sorted[1][..], &self.sorted[2][..]);
        let span = crate::parallel::SharedMut::new(&mut self.span[..]);
        // Worker t takes the cells from the first one holding charge n t / T on.
        let first_cell = |t: usize| cell_start.partition_point(|&s| s < n * t / workers).min(ncells);
        let run = |t: usize, ws: &mut BuildScratch| {
            ws.found.clear();
            let cells = if t == 0 { 0 } else { first_cell(t) }..if t + 1 == workers { ncells } else { first_cell(t + 1) };
            for c in cells {
                let (c0, c1) = (cell_start[c], cell_start[c + 1]);
                if c0 == c1 {
                    continue;
                }
                let (cx, cy, cz) = ((c % nc[0]) as i64, (c / nc[0]) % nc[1], c / (nc[0] * nc[1]));
                stencil_runs(cell_start, nc, cx, cy, cz, &mut ws.rows, &mut ws.runs);
                let room: usize = ws.runs.iter().map(|r| r.1 - r.0).sum::<usize>() + LANES;
                if ws.scratch.len() < room {
                    ws.scratch.resize(room, 0);
                }
                let BuildScratch { scratch, found, runs, .. } = &mut *ws;
                for &i in &by_cell[c0..c1] {
                    let mut k = 0;
                    for &(j0, j1) in runs.iter() {
                        // SAFETY: the charges by cell are < n; k + this run's candidates + LANES ≤ room ≤ scratch.len().
                        k = unsafe { near_partners(scratch, k, i, cart[i as usize], &by_cell[j0..j1], &sx[j0..j1], &sy[j0..j1], &sz[j0..j1], l, inv, r2max) };
                    }
                    let list = &mut scratch[..k];
                    list.sort_unstable();
                    // SAFETY: each charge is in one cell, and each cell has one worker.
                    *unsafe { span.get(i as usize) } = (t as u32, found.len() as u32, k as u32);
                    found.extend_from_slice(list);
                }
            }
        };
        match pool {
            Some(pool) if workers > 1 => {
                use rayon::prelude::*;
                pool.install(|| self.workers[..workers].par_iter_mut().enumerate().for_each(|(t, ws)| run(t, ws)));
            }
            _ => run(0, &mut self.workers[0]),
        }
        self.start.clear();
        self.start.push(0);
        self.max_partners = 0;
        let mut total = 0;
        for &(_, _, k) in &self.span {
            total += k as usize;
            self.start.push(total);
            self.max_partners = self.max_partners.max(k as usize);
        }
        self.partner.clear();
        self.partner.resize(total, 0);
        let (start, spans, found) = (&self.start[..], &self.span[..], &self.workers[..workers]);
        let copy = |range: std::ops::Range<usize>, out: &mut [u32]| {
            let base = start[range.start];
            for i in range {
                let (t, o, k) = spans[i];
                let (o, k) = (o as usize, k as usize);
                out[start[i] - base..start[i] - base + k].copy_from_slice(&found[t as usize].found[o..o + k]);
            }
        };
        match pool {
            Some(pool) if workers > 1 => {
                use rayon::prelude::*;
                let partner = crate::parallel::SharedMut::new(&mut self.partner[..]);
                pool.install(|| {
                    (0..n.div_ceil(COPY_CHUNK)).into_par_iter().for_each(|c| {
                        let range = c * COPY_CHUNK..((c + 1) * COPY_CHUNK).min(n);
                        // SAFETY: the chunks' lists are disjoint ranges of `partner`.
                        copy(range.clone(), unsafe { partner.range(start[range.start]..start[range.end]) });
                    })
                });
            }
            _ => copy(0..n, &mut self.partner[..]),
        }
        self.reference.clear();
        self.reference.extend_from_slice(cart);
        self.lengths = l;
        self.built = true;
        self.builds += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::electrostatics::special::erfc;

    /// A random slab of `n` charges in L × L × h, its binning coordinates and geometry.
    fn slab(n: usize, l: f64, h: f64, seed: u64, rs: &RealSpace) -> (Vec<[f64; 3]>, Vec<[f64; 3]>, Vec<f64>, PairGeometry) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let cart: Vec<[f64; 3]> = (0..n).map(|_| [rng.gen::<f64>() * l, rng.gen::<f64>() * l, (rng.gen::<f64>() - 0.5) * h]).collect();
        let q: Vec<f64> = (0..n).map(|_| if rng.gen::<bool>() { 2.0 } else { 1.0 }).collect();
        let cc = binning(&cart, l, h);
        let (ncell, reach) = rs.layout([l, l, h], [true, true, false]);
        (cart, cc, q, PairGeometry { periodic: [true, true, false], a: [[l, 0.0, 0.0], [0.0, l, 0.0], [0.0; 3]], ncell, reach })
    }

    fn binning(cart: &[[f64; 3]], l: f64, h: f64) -> Vec<[f64; 3]> {
        let zmin = cart.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
        cart.iter().map(|p| [(p[0] / l).rem_euclid(1.0), (p[1] / l).rem_euclid(1.0), ((p[2] - zmin) / h).clamp(0.0, 1.0)]).collect()
    }

    /// Evaluates `listed` (built once) at `cart` and asserts that it kept its list, that its
    /// energy and forces have the bits of a fresh list's, and that they agree with the cell-list
    /// path to 1e-12; returns the fresh list's forces. `box_` is (L, h, α, r_c).
    fn assert_kept_list_is_exact(listed: &mut RealSpace, cart: &[[f64; 3]], q: &[f64], g: &PairGeometry, box_: (f64, f64, f64, f64), what: &str) -> Vec<[f64; 3]> {
        let (l, h, alpha, rc) = box_;
        let cc = binning(cart, l, h);
        let mut f_kept = vec![[0.0; 3]; cart.len()];
        let e_kept = listed.compute(cart, &cc, q, g, &mut f_kept, true);
        assert_eq!(listed.list_builds(), 1, "{what}: the list is kept");
        let mut fresh = RealSpace::new(alpha, rc);
        let mut f_fresh = vec![[0.0; 3]; cart.len()];
        let e_fresh = fresh.compute(cart, &cc, q, g, &mut f_fresh, true);
        assert_eq!(e_kept.to_bits(), e_fresh.to_bits(), "{what}");
        assert!(f_kept.iter().zip(&f_fresh).all(|(a, b)| (0..3).all(|d| a[d].to_bits() == b[d].to_bits())), "{what}: a kept list gives the bits of a fresh one");
        let mut cells = RealSpace::new(alpha, rc);
        let mut f_cells = vec![[0.0; 3]; cart.len()];
        let e_cells = cells.compute_cells(cart, &cc, q, g, &mut f_cells);
        let scale = f_cells.iter().map(|f| f[0].abs().max(f[1].abs()).max(f[2].abs())).fold(0.0, f64::max);
        assert!((e_kept - e_cells).abs() <= 1e-12 * e_cells.abs(), "{what}: {e_kept} vs {e_cells}");
        assert!(f_kept.iter().zip(&f_cells).all(|(a, b)| (0..3).all(|d| (a[d] - b[d]).abs() <= 1e-12 * scale)), "{what}: forces differ from the cell list's");
        f_fresh
    }

    #[test]
    fn slab_pair_list_matches_the_cell_list_and_does_not_depend_on_its_build_time() {
        use rand::{Rng, SeedableRng};
        let (l, h, alpha, rc) = (10.0, 9.0, 1.05, 2.5);
        let mut listed = RealSpace::new(alpha, rc);
        let (mut cart, _, q, g) = slab(600, l, h, 7, &listed);
        let mut f_list = vec![[0.0; 3]; cart.len()];
        listed.compute(&cart, &binning(&cart, l, h), &q, &g, &mut f_list, true);
        assert_eq!(listed.list_builds(), 1);
        // Moves below half the skin (some across the periodic sides): the list is kept.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        let step = 0.5 * SKIN * rc / 3f64.sqrt() * 0.9;
        for p in cart.iter_mut() {
            for c in p.iter_mut() {
                *c += step * (2.0 * rng.gen::<f64>() - 1.0);
            }
            p[0] = p[0].rem_euclid(l);
            p[1] = p[1].rem_euclid(l);
        }
        let f_fresh = assert_kept_list_is_exact(&mut listed, &cart, &q, &g, (l, h, alpha, rc), "moves below half the skin");
        // Forces only: the same force bits, no energy.
        let mut fresh = RealSpace::new(alpha, rc);
        let mut f_only = vec![[0.0; 3]; cart.len()];
        assert_eq!(fresh.compute(&cart, &binning(&cart, l, h), &q, &g, &mut f_only, false), 0.0);
        assert!(f_only.iter().zip(&f_fresh).all(|(a, b)| (0..3).all(|d| a[d].to_bits() == b[d].to_bits())), "forces without the energy keep their bits");
        // A move beyond the skin rebuilds it: the others' z moves, within ±0.26 s, put the
        // centre of the displacements at most halfway to this one, > 0.5 s from it.
        cart[0][2] += 1.2 * SKIN * rc;
        let mut f = vec![[0.0; 3]; cart.len()];
        listed.compute(&cart, &binning(&cart, l, h), &q, &g, &mut f, true);
        assert_eq!(listed.list_builds(), 2);
    }

    /// What all charges share does not count against the skin: a uniform translation by
    /// 0.8 s (across the periodic sides) and a shear profile d_x from 0 at the bottom to 0.9 s
    /// at the top, each with the small random moves of the test above, keep the list, and the
    /// forces and energy have the bits of a fresh list's and agree with the cell-list path.
    #[test]
    fn slab_pair_list_is_kept_through_common_and_sheared_displacements() {
        use rand::{Rng, SeedableRng};
        let (l, h, alpha, rc) = (10.0, 9.0, 1.05, 2.5);
        let s = SKIN * rc;
        for (case, seed) in [("uniform", 21u64), ("sheared", 22)] {
            let mut listed = RealSpace::new(alpha, rc);
            let (mut cart, _, q, g) = slab(600, l, h, seed, &listed);
            let mut f = vec![[0.0; 3]; cart.len()];
            listed.compute(&cart, &binning(&cart, l, h), &q, &g, &mut f, true);
            let zmin = cart.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed + 1);
            let step = 0.5 * s / 3f64.sqrt() * 0.1;
            for p in cart.iter_mut() {
                let common = match case {
                    "uniform" => [0.8 * s / 3f64.sqrt(), -0.8 * s / 3f64.sqrt(), 0.8 * s / 3f64.sqrt()],
                    _ => [0.9 * s * (p[2] - zmin) / h, 0.0, 0.0],
                };
                for (a, c) in p.iter_mut().enumerate() {
                    *c += common[a] + step * (2.0 * rng.gen::<f64>() - 1.0);
                }
                p[0] = p[0].rem_euclid(l);
                p[1] = p[1].rem_euclid(l);
            }
            assert_kept_list_is_exact(&mut listed, &cart, &q, &g, (l, h, alpha, rc), case);
        }
    }

    #[test]
    fn slab_pair_list_equals_brute_force() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        // (L_x, L_y, h, reach, snapped): boxes of four stencil cells per side or on one side
        // (cells seen twice through two images), a box of seven, a wider one, a flat one (one
        // z cell) and an oblong one; each also with the charges snapped to a lattice of a
        // quarter cell, many of them on cell faces.
        let boxes = [(11.0, 12.0, 9.0, 4.9), (30.0, 11.0, 8.0, 4.9), (10.0, 10.0, 9.0, 2.75), (24.0, 18.0, 6.0, 2.2), (12.0, 12.0, 0.5, 3.0), (30.0, 8.0, 20.0, 1.9)];
        for (lx, ly, h, reach, snapped) in boxes.iter().flat_map(|&(lx, ly, h, r)| [(lx, ly, h, r, false), (lx, ly, h, r, true)]) {
            let n = 500;
            let mut cart: Vec<[f64; 3]> = (0..n).map(|_| [rng.gen::<f64>() * lx, rng.gen::<f64>() * ly, (rng.gen::<f64>() - 0.5) * h]).collect();
            if snapped {
                let w = [lx / (lx / (0.5 * reach)).floor(), ly / (ly / (0.5 * reach)).floor()];
                let zmin = cart.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
                for p in cart.iter_mut() {
                    p[0] = ((p[0] / w[0] * 4.0).round() * 0.25 * w[0]).rem_euclid(lx);
                    p[1] = ((p[1] / w[1] * 4.0).round() * 0.25 * w[1]).rem_euclid(ly);
                    p[2] = zmin + ((p[2] - zmin) / (0.5 * reach) * 4.0).round() * 0.125 * reach;
                }
            }
            let mut list = PairList::default();
            list.build(&cart, [lx, ly], reach, None);
            // Built on 2 and 3 threads, the same list.
            for threads in [2, 3] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let mut threaded = PairList::default();
                threaded.build(&cart, [lx, ly], reach, Some(&pool));
                assert_eq!((&threaded.start, &threaded.partner, threaded.max_partners), (&list.start, &list.partner, list.max_partners), "box {lx}×{ly}×{h}, {threads} threads");
            }
            let (l, inv) = ([lx, ly], [1.0 / lx, 1.0 / ly]);
            let mut pairs = 0;
            for i in 0..n {
                let want: Vec<u32> = ((i + 1)..n)
                    .filter(|&j| {
                        let d = min_image(&cart[i], &cart[j], l, inv);
                        d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < reach * reach
                    })
                    .map(|j| j as u32)
                    .collect();
                assert_eq!(&list.partner[list.start[i]..list.start[i + 1]], &want[..], "box {lx}×{ly}×{h}, charge {i}");
                pairs += want.len();
            }
            assert!(pairs > n, "box {lx}×{ly}×{h}: only {pairs} pairs");
            assert_eq!(list.max_partners, (0..n).map(|i| list.start[i + 1] - list.start[i]).max().unwrap());
        }
    }

    /// The AVX-512 compaction and build filter keep the same pairs with the same bits as the
    /// scalar forms, on candidate runs of every length mod 8 and on separations of exactly
    /// half a period (ties of the minimum-image rounding).
    #[cfg(any(all(target_arch = "x86_64", target_feature = "avx512f", target_feature = "avx512vl"), all(target_arch = "x86_64", target_feature = "avx2", not(all(target_arch = "x86_64", target_feature = "avx512f", target_feature = "avx512vl")))))]
    #[test]
    fn simd_compaction_and_build_filter_give_the_bits_of_the_scalar_forms() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (l, h, n) = ([8.0, 6.0], 5.0, 300);
        let inv = [1.0 / l[0], 1.0 / l[1]];
        let mut cart: Vec<[f64; 3]> = (0..n).map(|_| [rng.gen::<f64>() * l[0], rng.gen::<f64>() * l[1], (rng.gen::<f64>() - 0.5) * h]).collect();
        for k in 0..6 {
            cart[10 + k] = [cart[0][0] - 0.5 * l[0], cart[0][1] + if k % 2 == 0 { 0.5 * l[1] } else { 0.0 }, cart[0][2]];
        }
        let q: Vec<f64> = (0..n).map(|_| if rng.gen::<bool>() { 2e-14 } else { 1e-14 }).collect();
        let (rc2, reach2) = (2.6f64.powi(2), 2.9f64.powi(2));
        for i in [0usize, 3, 150, 299] {
            for len in [0usize, 1, 7, 8, 9, 63, 299] {
                let js: Vec<u32> = (0..n as u32).filter(|&j| j as usize != i).take(len).collect();
                let (mut a, mut b) = (PairBatch::default(), PairBatch::default());
                a.reserve(len + LANES);
                b.reserve(len + LANES);
                let ma = unsafe { compact(&mut a, 0, cart[i], q[i], &js, &cart, &q, l, inv, rc2) };
                let mb = unsafe { compact_scalar(&mut b, 0, cart[i], q[i], &js, &cart, &q, l, inv, rc2) };
                assert_eq!(ma, mb);
                assert_eq!(a.j[..ma], b.j[..mb]);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                for (va, vb) in [(&a.d[0], &b.d[0]), (&a.d[1], &b.d[1]), (&a.d[2], &b.d[2]), (&a.r2, &b.r2), (&a.qq, &b.qq)] {
                    assert_eq!(bits(&va[..ma]), bits(&vb[..mb]), "charge {i}, {len} candidates");
                }
                let coord = |d: usize| js.iter().map(|&j| cart[j as usize][d]).collect::<Vec<_>>();
                let (x, y, z) = (coord(0), coord(1), coord(2));
                let (mut oa, mut ob) = (vec![0u32; len + LANES], vec![0u32; len + LANES]);
                let ka = unsafe { near_partners(&mut oa, 0, i as u32, cart[i], &js, &x, &y, &z, l, inv, reach2) };
                let kb = unsafe { near_partners_scalar(&mut ob, 0, i as u32, cart[i], &js, &x, &y, &z, l, inv, reach2) };
                assert_eq!(oa[..ka], ob[..kb], "charge {i}, {len} candidates");
                if len == 299 && i < 200 {
                    assert!(ma > 10 && ka > 10, "too few kept to compare: {ma}, {ka}");
                }
            }
        }
    }

    #[test]
    fn table_matches_direct_kernel() {
        let alpha = 1.7;
        let rc = 3.2;
        let t = ScreenTable::new(alpha * alpha * rc * rc);
        for k in 1..2000 {
            let r = rc * k as f64 / 2000.0;
            let (e1, e2) = t.eval(alpha * alpha * r * r);
            let pot = 1.0 / r - alpha * e1;
            let exact = erfc(alpha * r) / r;
            assert!((pot - exact).abs() < 2e-14 * (1.0 / r), "r={r}: {pot} {exact}");
            let f = 1.0 / (r * r * r) + alpha.powi(3) * e2;
            let fex = (erfc(alpha * r) / r + 2.0 * alpha * FRAC_1_SQRT_PI * (-alpha * alpha * r * r).exp()) / (r * r);
            assert!((f - fex).abs() < 5e-14 / (r * r * r), "r={r}: {f} {fex}");
        }
    }
}
