//! Automatic choice of P3M parameters (α, r_c, mesh, order, differentiation, mesh
//! precision) for a target rms force error.
//!
//! For each order p ∈ {3…7}, each cutoff r_c on a grid of 25 between 1.5 d and
//! min(L_min/2, `R_CUT_MAX_SPACINGS` d), d = (V_occ/N)^{1/3} the mean spacing, and each
//! split of the budget s ΔF into a real-space share σ ∈ `REAL_SPACE_SHARES` and a mesh share √(1 − σ²): α is fixed by the Kolafa–Perram
//! estimate ΔF_r(α, r_c) = σ s ΔF, then the smallest mesh (near-uniform spacing, FFT-friendly
//! sizes, even M_z for a slab) with the Deserno–Holm estimate ΔF_k ≤ √(1 − σ²) s ΔF is taken
//! for ik (physics.md §4, "To choose"); s = [`SAFETY`] = 0.6 keeps the measured error below
//! the target. For a slab, analytical differentiation is tried as well from order
//! `AD_MIN_ORDER`, its mesh searched upwards from the ik mesh with the aliasing-sum
//! estimate (self-force included). Among these candidates the cheapest by a simple cost
//! model (pair candidates and pairs of the cell list, per-charge and per-stencil-point mesh
//! work, mesh points, FFT operations, half of them for ad; constants measured on the
//! 1000-charge bench bed, the streaming terms scaled up once an evaluation's working set
//! leaves the cache, as measured at N = 10⁵) wins. The model depends on N and the setting
//! only, never on timings, so that a configuration always gets the same parameters.
//!
//! A relative target ΔF = ε F_rms needs the rms force: it is measured with one P3M
//! evaluation at a coarse setting (1 % of a force scale estimated from the data), and
//! reported. For a slab each candidate gets its own box height, L_z = H_w + room +
//! `slab_gap(α, p, h)` ([`slab_gap`]) from the z extent H_w of the charges, the room left for them to
//! spread, and the mesh spacing h: the z-images are removed on the mesh
//! ([`super::p3m::images`]), so the gap holds two half-stencils and 5/α and does not grow with
//! the lateral period. The returned geometry fixes L_z, so that a solver built from the
//! report uses the box that was tuned.
//!
//! An analytically differentiated mesh runs in `f32` for relative targets from
//! [`SINGLE_PRECISION_MIN_RELATIVE`] up ([`mesh_precision`]; the cost model is that of `f64`,
//! so the other parameters do not depend on it).
//!
//! Estimates: see [`super::p3m::error`]. Units: forces \[N\], lengths \[m\].

use super::cell::Cell;
use super::p3m::error::{kspace_error, kspace_error_numeric, real_space_error};
use super::p3m::images::slab_gap;
use super::p3m::{fft_friendly, Differentiation, Geometry, P3m, P3mParams, Precision};
use crate::units::{EPSILON_0, K_E};

/// The accuracy asked for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Accuracy {
    /// Target rms force error \[N\].
    Absolute(f64),
    /// Target rms force error relative to the rms Coulomb force of the configuration.
    Relative(f64),
}

/// What [`tune`] chose and what it predicts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TuneReport {
    /// Chosen parameters.
    pub params: P3mParams,
    /// Geometry to build the solver with (a slab with its L_z fixed).
    pub geometry: Geometry,
    /// Predicted rms force error √(ΔF_r² + ΔF_k² + ΔF_gap²) \[N\].
    pub predicted_rms_error_newton: f64,
    /// Predicted real-space part ΔF_r \[N\].
    pub predicted_real_space_newton: f64,
    /// Predicted k-space part ΔF_k \[N\].
    pub predicted_kspace_newton: f64,
    /// Modelled error from the z-images of a slab \[N\] (see [`gap_error`]).
    pub predicted_gap_newton: f64,
    /// Predicted error relative to the measured rms force.
    pub predicted_relative: f64,
    /// Target rms force error \[N\].
    pub target_newton: f64,
    /// Measured rms Coulomb force of the configuration \[N\] (coarse P3M evaluation).
    pub rms_force_newton: f64,
    /// Cost-model estimate of one evaluation \[s\].
    pub estimated_cost_seconds: f64,
    /// Number of (order, r_c) candidates compared.
    pub candidates: usize,
}

struct Problem {
    n: usize,
    sum_q2: f64,
    sum_q4: f64,
    /// Box lengths [m]; for a slab without a given L_z, l[2] is NaN (each candidate gets
    /// its own, [`box_height`]).
    l: [f64; 3],
    v_occ: f64,
    /// Extent of the occupied region along z (slab) or the cell width [m].
    h_occ: f64,
    r_max: f64,
    slab: bool,
    /// Slab: measured z extent H_w [m], the room [m] left above it for the charges to
    /// spread, and whether L_z was given by the caller.
    h_w: f64,
    room: f64,
    lz_fixed: bool,
    geometry: Geometry,
}

/// The estimates are statistical and can be low by up to ~1.5× on a slab (measured against
/// the 2D Ewald sum), so the search aims at `SAFETY` × target.
pub const SAFETY: f64 = 0.6;

/// Cost model constants [s] per unit, fitted to the measured stages of one evaluation on the
/// bed of `chargedem bench --n 1000` (`P3M_BED=… P3M_SET=… examples/p3m_scan -- 1e-4
/// profile`, orders 4–7, meshes 20² × 36 … 48² × 72, r_c 1.8–2.9 mm, session 14):
/// real space 6.9 ns per pair within r_c on the kept list; a list build 5.3 ns per candidate
/// of the 5 × 5 × 5 cell stencil (plus ~350 ns per charge, the same for every setting);
/// assignment and interpolation together ~70 ns per charge plus 0.98 ns per charge and
/// stencil point (p³), plus ~0.5 ns per mesh point (clearing, the potential read back);
/// 0.36 ns per point·log₂ for the forward and one inverse real-to-complex transform of
/// analytical differentiation (twice that for the four transforms of ik). The choice
/// depends on their ratios.
const C_CANDIDATE: f64 = 5.3e-9;
const C_PAIR: f64 = 6.9e-9;
const C_CHARGE: f64 = 70e-9;
const C_STENCIL: f64 = 0.98e-9;
const C_POINT: f64 = 0.5e-9;
const C_FFT: f64 = 0.3e-9;
/// Slab: evaluations per pair-list build in a sheared run (`chargedem bench --model full`
/// reports the builds: 8.6 at N = 1000, ~6 at N = 10⁵), over which a build is spread. Fitted
/// with the pair list's skin at 0.1 r_c; at 0.2 (session 24) a list lasts ~15 evaluations at
/// both sizes, but this and `C_PAIR` are kept as fitted, since refitting them would move
/// the tuned settings, and with them every charged trajectory.
const LIST_REUSE: f64 = 7.0;

/// FFT work of analytical differentiation relative to ik: one inverse transform instead of
/// three (measured 0.45–0.5× on the reference slab's meshes, `p3m_scan -- 1e-4 ad`).
const AD_FFT_SHARE: f64 = 0.5;

/// Working set of one evaluation [bytes] up to which the mesh work costs what it does on the
/// 1000-charge bed (everything in a core's L2), and from which it costs
/// [`MESH_OUT_OF_CACHE`] times that; geometric in between. Per charge ~64 bytes of
/// coordinates, charge and force plus 60 p of stencil; per mesh point 32 (the real mesh, the
/// spectrum, the product, the potential).
const CACHED_BYTES: f64 = 4.0 * 1048576.0;
const STREAMED_BYTES: f64 = 64.0 * 1048576.0;
/// Measured on the bed of `chargedem bench --n 100000` against the constants above: the FFT
/// 0.56–0.64 ns per point·log₂ (meshes 144² × 32 … 256² × 48; 0.32–0.38 at N = 1000 on
/// meshes of 27 000–166 000 points), assignment and interpolation ~147 ns per charge plus
/// 1.16 ns per charge and stencil point (orders 4–7), while real space costs 7.5 ns per
/// pair (+9 %): the passes that stream the charges and the mesh slow down.
const MESH_OUT_OF_CACHE: f64 = 1.7;

/// The factor on the mesh work of an evaluation whose working set is `bytes`.
fn mesh_cache_factor(bytes: f64) -> f64 {
    if bytes <= CACHED_BYTES {
        1.0
    } else if bytes >= STREAMED_BYTES {
        MESH_OUT_OF_CACHE
    } else {
        MESH_OUT_OF_CACHE.powf((bytes / CACHED_BYTES).ln() / (STREAMED_BYTES / CACHED_BYTES).ln())
    }
}

fn cost(pr: &Problem, r_c: f64, p: usize, m: [usize; 3], diff: Differentiation) -> f64 {
    let n = pr.n as f64;
    let rho = n / pr.v_occ;
    let pairs = 0.5 * n * rho * 4.0 / 3.0 * std::f64::consts::PI * r_c.powi(3);
    let s = 2.5 * r_c;
    let cand = 0.5 * n * rho * s * s * s.min(pr.h_occ.max(r_c));
    // The slab real space runs on a kept pair list (see `real_space`) when the skinned
    // cutoff is below half the shorter period; otherwise every call searches the cells.
    let list = pr.slab && r_c * (1.0 + super::p3m::real_space::SKIN) < pr.r_max;
    let search = if list { cand / LIST_REUSE } else { cand };
    let mt = (m[0] * m[1] * m[2]) as f64;
    let share = if diff == Differentiation::Analytical { AD_FFT_SHARE } else { 1.0 };
    let fft = 3.0 * mt * mt.log2() * 0.8 * share;
    let p3 = (p * p * p) as f64;
    // The stencil arithmetic does not slow out of cache (1.16 against 0.98 ns per charge and
    // stencil point at N = 10⁵); the streaming passes do.
    let streamed = C_CHARGE * n + C_POINT * mt + C_FFT * fft;
    let bytes = n * (64 + super::p3m::assignment::stencil_bytes(p)) as f64 + 32.0 * mt;
    C_CANDIDATE * search + C_PAIR * pairs.min(cand) + C_STENCIL * n * p3 + mesh_cache_factor(bytes) * streamed
}

fn problem(pos: &[[f64; 3]], q: &[f64], geometry: &Geometry) -> Result<Problem, String> {
    let n = pos.len();
    if n == 0 || q.len() != n {
        return Err(format!("tune: need as many charges as positions (> 0), got {} and {}", n, q.len()));
    }
    let sum_q2: f64 = q.iter().map(|x| x * x).sum();
    let sum_q4: f64 = q.iter().map(|x| x.powi(4)).sum();
    if !(sum_q2 > 0.0 && sum_q2.is_finite()) {
        return Err("tune: all charges are zero or not finite".to_string());
    }
    match *geometry {
        Geometry::Slab { lx, ly, lz } => {
            let zmin = pos.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
            let zmax = pos.iter().map(|p| p[2]).fold(f64::NEG_INFINITY, f64::max);
            let h = zmax - zmin;
            let h_occ = h.max((lx * ly / n as f64).sqrt());
            Ok(Problem {
                n,
                sum_q2,
                sum_q4,
                l: [lx, ly, lz.unwrap_or(f64::NAN)],
                v_occ: lx * ly * h_occ,
                h_occ,
                r_max: 0.5 * lx.min(ly),
                slab: true,
                h_w: h,
                room: 0.0,
                lz_fixed: lz.is_some(),
                geometry: *geometry,
            })
        }
        Geometry::Periodic { cell } => {
            let c = Cell::new(cell)?;
            let w = c.widths();
            Ok(Problem {
                n,
                sum_q2,
                sum_q4,
                l: c.lengths(),
                v_occ: c.volume,
                h_occ: w[2],
                r_max: 0.5 * w[0].min(w[1]).min(w[2]),
                slab: false,
                h_w: 0.0,
                room: 0.0,
                lz_fixed: true,
                geometry: *geometry,
            })
        }
    }
}

/// Modelled rms force error \[N\] left by the image correction of a slab
/// ([`super::p3m::images`]): the Gaussian part of the kernel at the nearest image, which is
/// g' = L_z − H_w − (p + 1) h_z away from the charges' stencils: ΔF_gap = F_near e^{−(α g')²},
/// with F_near = k_e ⟨q²⟩/d² the near-field force scale (d the mean spacing). Below 1e-10
/// F_near at the gap of [`slab_gap`].
pub fn gap_error(f_near: f64, alpha: f64, clearance: f64) -> f64 {
    f_near * (-(alpha * clearance.max(0.0)).powi(2)).exp()
}

/// Slab: the box height [m] for splitting parameter `alpha`, order `p` and M_x = `m0` (the
/// near-uniform spacing h = L_x/M_x): H_w + room + `slab_gap(α, p, h)` ([`slab_gap`]); the given L_z if
/// it was fixed, or `None` where that box is too low for the gap. Periodic: the cell height.
fn box_height(pr: &Problem, alpha: f64, p: usize, m0: usize) -> Option<f64> {
    if !pr.slab {
        return Some(pr.l[2]);
    }
    let h = pr.l[0] / m0 as f64;
    let need = pr.h_w + pr.room + slab_gap(alpha, p, h);
    if !pr.lz_fixed {
        return Some(need);
    }
    (pr.l[2] >= need).then_some(pr.l[2])
}

/// Near-uniform mesh with M_x = `m0` (made FFT-friendly and even) for order `p` in a box of
/// height `lz` [m].
fn mesh_for(pr: &Problem, m0: usize, p: usize, lz: f64) -> [usize; 3] {
    // Even M_x: the real-to-complex transform along x (realfft) halves an even length; an
    // odd one runs as a full complex transform.
    let m0 = fft_friendly(m0, true);
    let h = pr.l[0] / m0 as f64;
    // A slab mesh needs more than p + 1 planes (`slab_box_height`).
    let mz_min = if pr.slab { p + 2 } else { p };
    [m0, fft_friendly(((pr.l[1] / h).ceil() as usize).max(p), false), fft_friendly(((lz / h).ceil() as usize).max(mz_min), pr.slab)]
}

/// Slab box height, in units of the charges' z extent, at which the k-space estimates were
/// calibrated against the 2D Ewald sum (predicted/measured 0.85–1.4; sessions 2–7, when the
/// box rule was L_z ≥ 2.3 H_w).
const ESTIMATE_GAP_FACTOR: f64 = 2.3;

/// Mesh and box lengths [m] at which to evaluate the k-space estimates of mesh `m` (order
/// `p`) in a box of height `lz` [m]. The estimates model N charges spread over the whole box,
/// so for a slab they fall as the vacuum gap grows (∝ L_z^{−1/2} at a fixed spacing), while
/// the measured mesh error, once the images are removed, does not depend on the gap (the
/// reference bed at 1e-4: 4.27e-5 in a 16.6 mm and in a 22.4 mm box, same spacing;
/// `p3m_scan -- 1e-4 ab`). So a slab is estimated in the box of calibration,
/// L_z' = 2.3 H_w + room (at least p + 2 planes), with M_z scaled to keep the spacing,
/// whether that is above or below L_z; a periodic cell as it is. Estimated in its own box, a
/// thin wide slab (L = 40 mm, H = 3 mm, 800 charges, L_z = 5.2 H) measured 2.2× its estimate
/// and missed the target (1.28e-3 at 1e-3).
fn estimate_box(pr: &Problem, lz: f64, m: [usize; 3], p: usize) -> ([usize; 3], [f64; 3]) {
    if !pr.slab {
        return (m, pr.l);
    }
    let l_est = ESTIMATE_GAP_FACTOR * pr.h_w + pr.room;
    let mz = ((m[2] as f64 * l_est / lz).round() as usize).max(p + 2);
    ([m[0], m[1], mz], [pr.l[0], pr.l[1], mz as f64 * lz / m[2] as f64])
}

/// Lowest order at which the tuner tries analytical differentiation. At order 4 the
/// estimate (self-force included) was right on a 300-charge slab but 2× high on the
/// reference bed, and ad at order 4 needs a finer mesh than ik (its error is ~2× ik's on
/// the same mesh); from order 5 the estimate matched the measured error within 1.35×.
const AD_MIN_ORDER: usize = 5;

/// Shares of the error budget s·ΔF given to real space (the rest, √(1 − share²), to the
/// mesh): the budget can be split unevenly where one part is cheap. 1/√2 is the even split.
const REAL_SPACE_SHARES: [f64; 5] = [0.35, 0.55, std::f64::consts::FRAC_1_SQRT_2, 0.85, 0.95];

/// Largest cutoff tried, in mean spacings. Without it the grid of cutoffs spans up to half the
/// lateral period and coarsens as the box widens: at N = 10^5 (L = 100 mm) its steps were
/// 2 mm, and the tuner took r_c = 3.5 mm where 2.3 mm is the cost optimum at N = 1000. The
/// optimum stays near 2.5 d from 1e-3 to 1e-5 (the reference bed, L/2 = 5.2 d).
const R_CUT_MAX_SPACINGS: f64 = 6.0;

/// Most mesh refinements tried for analytical differentiation above the ik mesh.
const AD_MESH_STEPS: usize = 8;

/// Best setting for an absolute target [N]: (params, L_z, ΔF_r, ΔF_k, cost, candidates),
/// L_z [m] the box height of the setting ([`box_height`]).
/// With `with_ad`, a slab also tries analytical differentiation (orders ≥ [`AD_MIN_ORDER`]): its k-space
/// error has no closed form, so its mesh is searched upwards from the ik mesh with the
/// aliasing-sum estimate [`kspace_error_numeric`], and only where it could beat the best
/// cost so far (ad's cost on the ik mesh is a lower bound).
fn search(pr: &Problem, target: f64, with_ad: bool) -> Option<(P3mParams, f64, f64, f64, f64, usize)> {
    let d = (pr.v_occ / pr.n as f64).cbrt();
    let r_lo = (1.5 * d).min(pr.r_max);
    let r_hi = pr.r_max.min(R_CUT_MAX_SPACINGS * d);
    let steps = 24;
    let mut best: Option<(P3mParams, f64, f64, f64, f64)> = None;
    let mut count = 0;
    let budget = SAFETY * target;
    // ik first, for every (order, r_c, split): its best cost then prunes the ad candidates.
    let mut ik = Vec::new();
    let consider = |diff: Differentiation, (p, r_c, alpha, dfr, _): (usize, f64, f64, f64, f64), m: [usize; 3], lz: f64, dfk: f64, best: &mut Option<(P3mParams, f64, f64, f64, f64)>| {
        let c = cost(pr, r_c, p, m, diff);
        if best.as_ref().is_none_or(|b| c < b.4) {
            *best = Some((P3mParams { alpha, r_cut: r_c, mesh: m, order: p, differentiation: diff, precision: Precision::Double }, lz, dfr, dfk, c));
        }
    };
    for p in 3..=7 {
        for s in 0..=steps {
            let r_c = r_lo + (r_hi - r_lo) * s as f64 / steps as f64;
            for share in REAL_SPACE_SHARES {
                let (real_goal, goal) = (share * budget, (1.0 - share * share).sqrt() * budget);
                // Kolafa–Perram solved for α.
                let arg = 2.0 * K_E * pr.sum_q2 / (real_goal * (pr.n as f64 * r_c * pr.v_occ).sqrt());
                let alpha = if arg > std::f64::consts::E { arg.ln().sqrt() / r_c } else { 1.0 / r_c };
                let dfr = real_space_error(pr.sum_q2, pr.n, r_c, alpha, pr.v_occ);
                // Smallest near-uniform mesh meeting the k-space goal.
                let mut m0 = p.max(2);
                count += 1;
                while m0 <= 1024 {
                    m0 = fft_friendly(m0, true);
                    let Some(lz) = box_height(pr, alpha, p, m0) else {
                        m0 += 1;
                        continue;
                    };
                    let m = mesh_for(pr, m0, p, lz);
                    let (me, le) = estimate_box(pr, lz, m, p);
                    let dfk = kspace_error(pr.sum_q2, pr.n, alpha, p, me, le);
                    if dfk <= goal {
                        consider(Differentiation::Ik, (p, r_c, alpha, dfr, goal), m, lz, dfk, &mut best);
                        ik.push(((p, r_c, alpha, dfr, goal), m));
                        break;
                    }
                    m0 += 1;
                }
            }
        }
    }
    if with_ad && pr.slab {
        for (cand, m_ik) in ik {
            let (p, r_c, alpha, _, goal) = cand;
            if p < AD_MIN_ORDER || best.as_ref().is_some_and(|b| cost(pr, r_c, p, m_ik, Differentiation::Analytical) >= b.4) {
                continue;
            }
            let mut m0 = m_ik[0];
            for _ in 0..AD_MESH_STEPS {
                m0 = fft_friendly(m0, true);
                let Some(lz) = box_height(pr, alpha, p, m0) else {
                    m0 += 1;
                    continue;
                };
                let m = mesh_for(pr, m0, p, lz);
                if best.as_ref().is_some_and(|b| cost(pr, r_c, p, m, Differentiation::Analytical) >= b.4) {
                    break;
                }
                let (me, le) = estimate_box(pr, lz, m, p);
                let dfk = kspace_error_numeric(pr.sum_q2, pr.sum_q4, pr.n, alpha, p, me, le, true);
                if dfk <= goal {
                    consider(Differentiation::Analytical, cand, m, lz, dfk, &mut best);
                    break;
                }
                m0 = m[0] + 1;
            }
        }
    }
    best.map(|(p, lz, a, b, c)| (p, lz, a, b, c, count))
}

/// Chooses P3M parameters for `target` on the configuration (`pos` \[m\], `q` \[C\]) in
/// `geometry`, preferring the cheapest setting; see the module docs.
///
/// # Errors
/// If there are no charges, the lengths differ, the geometry is invalid, or no mesh up to
/// 1024 points per axis reaches the target.
pub fn tune(target: Accuracy, pos: &[[f64; 3]], q: &[f64], geometry: &Geometry) -> Result<TuneReport, String> {
    tune_with_room(target, pos, q, geometry, 0.0)
}

/// As [`tune`] for a slab (periods `lx`, `ly` \[m\], L_z from the data) whose charges may later
/// span up to `span` \[m\] in z (the distance between the walls): the box gets the gap that the
/// target needs plus span − H_w, and the mesh is searched in that box.
///
/// # Errors
/// As [`tune`].
pub fn tune_slab_spanning(target: Accuracy, pos: &[[f64; 3]], q: &[f64], lx: f64, ly: f64, span: f64) -> Result<TuneReport, String> {
    tune_with_room(target, pos, q, &Geometry::slab(lx, ly), span)
}

/// [`tune`], with a slab box that leaves room for the charges to span `span` [m] in z (0: none).
fn tune_with_room(target: Accuracy, pos: &[[f64; 3]], q: &[f64], geometry: &Geometry, span: f64) -> Result<TuneReport, String> {
    let mut pr = problem(pos, q, geometry)?;
    let extra = (span - pr.h_w).max(0.0);
    let n = pr.n as f64;
    // Force scale: near field k_e q²/d² plus, for a slab, the mean field of the net charge.
    let d = (pr.v_occ / n).cbrt();
    let q2m = pr.sum_q2 / n;
    let qt: f64 = q.iter().sum();
    let f_near = K_E * q2m / (d * d);
    let mut scale = f_near;
    if pr.slab {
        scale += q2m.sqrt() * qt.abs() / (2.0 * EPSILON_0 * pr.l[0] * pr.l[1]) / 3f64.sqrt();
    }
    let (coarse, coarse_lz, ..) = search(&pr, 1e-2 * scale, false).ok_or("tune: no coarse setting found")?;
    let mut solver = P3m::new(coarse, with_box(&pr, coarse_lz))?;
    let mut f = vec![[0.0; 3]; pos.len()];
    solver.try_compute(pos, q, &mut f)?;
    let f_rms = (f.iter().map(|v| v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sum::<f64>() / n).sqrt();
    let target_newton = match target {
        Accuracy::Absolute(a) => a,
        Accuracy::Relative(r) => r * f_rms,
    };
    if !(target_newton.is_finite() && target_newton > 0.0) {
        return Err(format!("tune: target must be finite and positive, got {target:?} ({target_newton} N)"));
    }
    pr.room = extra;
    let (mut params, lz, dfr, dfk, c, count) =
        search(&pr, target_newton, true).ok_or_else(|| format!("tune: no mesh up to 1024 reaches {target_newton:e} N"))?;
    params.precision = mesh_precision(target_newton / f_rms, params.differentiation);
    let dfg = if pr.slab { gap_error(f_near, params.alpha, lz - pr.h_w - (params.order + 1) as f64 * lz / params.mesh[2] as f64) } else { 0.0 };
    let pred = (dfr * dfr + dfk * dfk + dfg * dfg).sqrt();
    Ok(TuneReport {
        params,
        geometry: with_box(&pr, lz),
        predicted_rms_error_newton: pred,
        predicted_real_space_newton: dfr,
        predicted_kspace_newton: dfk,
        predicted_gap_newton: dfg,
        predicted_relative: pred / f_rms,
        target_newton,
        rms_force_newton: f_rms,
        estimated_cost_seconds: c,
        candidates: count,
    })
}

/// Smallest relative target at which an analytically differentiated mesh runs in `f32`
/// ([`Precision::Single`]); tighter targets, and ik, keep `f64`. `f32` adds ~3e-7 of the rms force in
/// quadrature (`examples/p3m_scan` on the bench bed of N = 1000 against the 2D Ewald sum,
/// f64 → f32: 4.16e-5 → 4.16e-5 at a target of 1e-4, 3.75e-6 → 3.76e-6 at 1e-5,
/// 5.17e-7 → 5.88e-7 at 1e-6): added in quadrature to an error at a target of 1e-5 or
/// looser, it changes it by well under 1 %.
pub const SINGLE_PRECISION_MIN_RELATIVE: f64 = 1e-5;

/// The mesh precision for a relative target `relative` (target / rms force) and the
/// differentiation `differentiation`: `f32` from [`SINGLE_PRECISION_MIN_RELATIVE`] up with
/// analytical differentiation, `f64` otherwise. Analytical differentiation removes the net
/// mesh force in f64 after the interpolation, so the f32 mesh keeps momentum conserved to
/// f64 rounding; ik conserves it only as exactly as the mesh is summed (with `f32`, the tuned
/// ik slab of the Python test `test_p3m_matches_ewald2d_to_the_accuracy_asked` failed its
/// net-force check, |ΣF| < 1e-9 F_rms N), so it keeps `f64`.
pub fn mesh_precision(relative: f64, differentiation: Differentiation) -> Precision {
    if relative >= SINGLE_PRECISION_MIN_RELATIVE && differentiation == Differentiation::Analytical {
        Precision::Single
    } else {
        Precision::Double
    }
}

/// Predicted rms force error \[N\] of `params` on this configuration (Kolafa–Perram plus
/// Deserno–Holm for ik, the aliasing-sum estimate for analytical differentiation), in the
/// given slab box or, for a slab without a fixed L_z, the box of the gap rule
/// (`box_height`).
///
/// # Errors
/// As [`tune`] for invalid input.
pub fn predicted_error(params: &P3mParams, pos: &[[f64; 3]], q: &[f64], geometry: &Geometry) -> Result<f64, String> {
    let pr = problem(pos, q, geometry)?;
    // A given box too low for the gap is estimated as it is.
    let lz = box_height(&pr, params.alpha, params.order, params.mesh[0]).unwrap_or(pr.l[2]);
    let (m, l) = estimate_box(&pr, lz, params.mesh, params.order);
    let dfr = real_space_error(pr.sum_q2, pr.n, params.r_cut, params.alpha, pr.v_occ);
    let dfk = match params.differentiation {
        Differentiation::Ik => kspace_error(pr.sum_q2, pr.n, params.alpha, params.order, m, l),
        Differentiation::Analytical => kspace_error_numeric(pr.sum_q2, pr.sum_q4, pr.n, params.alpha, params.order, m, l, true),
    };
    Ok((dfr * dfr + dfk * dfk).sqrt())
}

/// The cost model's estimate \[s\] of one evaluation of `params` on this configuration, the
/// figure [`tune`] minimises (to check the model against measured times).
///
/// # Errors
/// As [`predicted_error`].
pub fn estimated_cost(params: &P3mParams, pos: &[[f64; 3]], q: &[f64], geometry: &Geometry) -> Result<f64, String> {
    let pr = problem(pos, q, geometry)?;
    Ok(cost(&pr, params.r_cut, params.order, params.mesh, params.differentiation))
}

/// The problem's geometry with a slab box of height `lz` [m] (periodic cells unchanged).
fn with_box(pr: &Problem, lz: f64) -> Geometry {
    match pr.geometry {
        Geometry::Slab { lx, ly, .. } => Geometry::Slab { lx, ly, lz: Some(lz) },
        g => g,
    }
}
