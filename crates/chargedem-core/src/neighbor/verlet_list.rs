//! Verlet (neighbor) list with a skin, built from a [`CellGrid`].
//!
//! A pair (i, j), i < j, is listed when |x_i − x_j + s| < R_i + R_j + skin, with s the image
//! shift of the minimum image at build time. The list is valid until some particle has moved by
//! more than skin/2 since the build ([`VerletList::needs_rebuild`]). Wall–wall pairs are never
//! listed: wall grains do not interact with each other.
//!
//! Near list. Only a few listed pairs touch (one in five to six on the reference bed), and the
//! list lives for ~100 steps, so testing every listed pair every step is most of the cost of
//! finding contacts. [`VerletList::build_near`] keeps the indices of the listed pairs with
//! |x_i − x_j + s| < R_i + R_j + s_near (s_near = [`NEAR_FRACTION`] × skin), plus every pair
//! with contact state. Until some particle has moved more than s_near/2 since that selection
//! ([`VerletList::near_limit2`]), a pair left out cannot touch, so testing the near pairs
//! finds exactly the touching pairs, in pair order: the result is identical whether or not
//! the near list is used, and whenever it is rebuilt. The selection also stores each near
//! pair's (R_i + R_j)² ([`VerletList::near_reach2`]), so that the per-step touching test
//! streams one bound per pair instead of gathering two radii.
//!
//! Image codes. The image shifts of a build take a handful of values: each component is ±0 or
//! ±L_d (±2L_x across a Lees–Edwards boundary, less the shear part nΔ). A pair stores a
//! one-byte code into a table of [`IMAGE_CODES`] shifts ([`VerletList::images`]) instead of
//! the 24-byte vector: the per-step passes over the pairs (near selection, touching test,
//! contact kernel) stream 9 bytes per pair instead of 32, and the table stays in L1. Each
//! table entry holds the bits the shift was built with (the sign of a zero included), so the
//! code changes no result.

use super::cell_list::{CellGrid, SlotRun};
use crate::domain::Domain;
use crate::error::Result;
use crate::state::Kind;

/// Half neighbor list in pair form (pair k is `(first[k], second[k])` with image shift
/// `images()[image()[k]]`).
#[derive(Debug, Clone)]
pub struct VerletList {
    /// Skin distance added to the contact distance \[m\].
    pub skin: f64,
    first: Vec<u32>,
    second: Vec<u32>,
    image: Vec<u8>,
    /// Shift [m] of each image code at the current offset.
    images: [[f64; 3]; IMAGE_CODES],
    /// Periods [m] of the last build (0 for an open axis); whether it was a Lees–Edwards build.
    periods: [f64; 3],
    sheared: bool,
    /// Positions at the last build (n, 3) \[m\].
    pub reference: Vec<[f64; 3]>,
    /// Number of builds so far.
    pub builds: u64,
    grid: CellGrid,
    max_index: usize,
    near: Vec<u32>,
    /// (R_i + R_j)² [m²] of each near pair, aligned with `near` (the touching test's bound).
    near_reach2: Vec<f64>,
    /// Positions at the last near-list selection (n, 3) [m].
    near_reference: Vec<[f64; 3]>,
    /// Number of near-list selections so far.
    pub near_builds: u64,
    /// Lees–Edwards offset Δ [m] at the last build.
    build_offset: f64,
    /// Offset Δ [m] the shifts are set for now.
    offset: f64,
    /// Offset Δ [m] at the last near selection.
    near_offset: f64,
    /// max_i |x_i(near selection) − x_i(build)| [m]; ∞ for a Lees–Edwards list and when the
    /// two reference arrays differ in length (see [`VerletList::near_bounds_list`]).
    near_drift: f64,
    /// Per-run pair buffers of the threaded build.
    runs: Vec<(Vec<u32>, Vec<u32>, Vec<u8>)>,
    /// Per-run buffers of the threaded near selection (pairs and their (R_i + R_j)²).
    near_runs: Vec<(Vec<u32>, Vec<f64>)>,
    /// The particles' coordinates, radii and wall flags in cell order (the plain build's).
    by_slot: BySlot,
}

/// Per slot of [`CellGrid::particles_by_cell`]: the particle's x, y, z [m], radius [m] and
/// wall flag (all bits set for a wall grain), so that the candidates of a run of slots are
/// contiguous in memory (vector loads, no gathers).
#[derive(Debug, Clone, Default)]
struct BySlot {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    radius: Vec<f64>,
    wall: Vec<u32>,
}

impl BySlot {
    fn fill(&mut self, order: &[u32], positions: &[[f64; 3]], radius: &[f64], kind: &[Kind]) {
        let at = |i: &u32| *i as usize;
        for (d, v) in [&mut self.x, &mut self.y, &mut self.z].into_iter().enumerate() {
            v.clear();
            v.extend(order.iter().map(|i| positions[at(i)][d]));
        }
        self.radius.clear();
        self.radius.extend(order.iter().map(|i| radius[at(i)]));
        self.wall.clear();
        self.wall.extend(order.iter().map(|i| if kind[at(i)].is_wall() { u32::MAX } else { 0 }));
    }
}

/// What the near selection reads.
struct NearPairs<'a> {
    first: &'a [u32],
    second: &'a [u32],
    image: &'a [u8],
    images: &'a [[f64; 3]; IMAGE_CODES],
    positions: &'a [[f64; 3]],
    radius: &'a [f64],
    delta_max: &'a [f64],
    s_near: f64,
}

impl NearPairs<'_> {
    /// The near pairs among `ks` into `out` (cleared first), increasing, with their
    /// (R_i + R_j)² into `reach2`; branch-free.
    ///
    /// # Safety
    /// Every k in `ks` indexes the pair arrays and `delta_max`, and every particle index of
    /// the pairs indexes `positions` and `radius`.
    unsafe fn select(&self, ks: std::ops::Range<usize>, out: &mut Vec<u32>, reach2: &mut Vec<f64>) {
        out.clear();
        out.reserve(ks.len());
        reach2.clear();
        reach2.reserve(ks.len());
        let (dst, dst2) = (out.as_mut_ptr(), reach2.as_mut_ptr());
        #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
        let (mut count, ks) = {
            let (count, done) = self.select_avx2(ks.clone(), dst, dst2);
            (count, ks.start + done..ks.end)
        };
        #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
        let mut count = 0usize;
        for k in ks {
            let (i, j) = (*self.first.get_unchecked(k) as usize, *self.second.get_unchecked(k) as usize);
            let (pi, pj, ri, rj) = (*self.positions.get_unchecked(i), *self.positions.get_unchecked(j), *self.radius.get_unchecked(i), *self.radius.get_unchecked(j));
            let s = self.images[image_index(*self.image.get_unchecked(k))];
            let d = [pi[0] - pj[0] + s[0], pi[1] - pj[1] + s[1], pi[2] - pj[2] + s[2]];
            let contact = ri + rj;
            let reach = contact + self.s_near;
            let keep = d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < reach * reach || *self.delta_max.get_unchecked(k) != 0.0;
            // count ≤ number of pairs seen ≤ capacity.
            *dst.add(count) = k as u32;
            *dst2.add(count) = contact * contact;
            count += keep as usize;
        }
        reach2.set_len(count);
        out.set_len(count);
    }

    /// The AVX2 form of [`select`](Self::select)'s test, four pairs of `ks` at a time (the
    /// rest is left to the scalar loop): r² as [`crate::simd::separation2_of_four`] forms it,
    /// the bounds ((R_i + R_j) + s_near)² and the kept (R_i + R_j)² in the scalar order, the
    /// state test as `!= 0.0` (a −0.0 has none here, a NaN has). Returns the number written
    /// to `dst`/`dst2` and the number of pairs tested.
    ///
    /// # Safety
    /// As for [`select`](Self::select); `dst` and `dst2` have room for `ks.len()` slots.
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    #[inline(always)]
    unsafe fn select_avx2(&self, ks: std::ops::Range<usize>, dst: *mut u32, dst2: *mut f64) -> (usize, usize) {
        use crate::simd::{pack32, pack64, separation2_of_four};
        use std::arch::x86_64::*;
        let s_near = _mm256_set1_pd(self.s_near);
        let lanes = _mm_setr_epi32(0, 1, 2, 3);
        let mut count = 0;
        let mut k0 = ks.start;
        while k0 + 4 <= ks.end {
            let k = [k0, k0 + 1, k0 + 2, k0 + 3];
            let r2 = separation2_of_four(k, self.first, self.second, self.image, self.images, self.positions);
            let radius = |of: &[u32]| {
                let r = k.map(|k| *self.radius.get_unchecked(*of.get_unchecked(k) as usize));
                _mm256_set_pd(r[3], r[2], r[1], r[0])
            };
            let contact = _mm256_add_pd(radius(self.first), radius(self.second));
            let reach = _mm256_add_pd(contact, s_near);
            let near = _mm256_cmp_pd::<_CMP_LT_OQ>(r2, _mm256_mul_pd(reach, reach));
            let state = _mm256_cmp_pd::<_CMP_NEQ_UQ>(_mm256_loadu_pd(self.delta_max.as_ptr().add(k0)), _mm256_setzero_pd());
            let keep = _mm256_movemask_pd(_mm256_or_pd(near, state)) as usize;
            _mm_storeu_si128(dst.add(count) as *mut __m128i, pack32(_mm_add_epi32(_mm_set1_epi32(k0 as i32), lanes), keep));
            _mm256_storeu_pd(dst2.add(count), pack64(_mm256_mul_pd(contact, contact), keep));
            count += keep.count_ones() as usize;
            k0 += 4;
        }
        (count, k0 - ks.start)
    }
}

/// Near-list skin as a fraction of the Verlet skin (s_near = 0.1 skin; measured on the
/// reference bed, see [`VerletList::build_near`]).
pub const NEAR_FRACTION: f64 = 0.1;

/// Size of the table of image shifts ([`VerletList::images`]): code = d_x + 8 d_y + 32 d_z,
/// with the digit d of a component taken from `image_component` (x: 0..6; y, z: 0..4).
pub const IMAGE_CODES: usize = 128;

/// The index of an image code into the table (a no-op on valid codes, and what lets the
/// compiler drop the bounds check).
#[inline(always)]
pub fn image_index(code: u8) -> usize {
    code as usize & (IMAGE_CODES - 1)
}

/// Shift component [m] of digit `d` for the period `l` [m] (0 for an open axis), before the
/// shear part: +0, +L, −L, −0 (a negated zero, which the half-stencil build writes when it
/// swaps a pair), +2L, −2L.
#[inline]
fn image_component(d: usize, l: f64) -> f64 {
    [0.0, l, -l, -0.0, 2.0 * l, -2.0 * l, f64::NAN, f64::NAN][d & 7]
}

/// The digit of shift component `v` [m] for the period `l` [m]: the first d whose
/// [`image_component`] has the bits of `v`, among the first `digits`.
#[inline]
fn image_digit(v: f64, l: f64, digits: usize) -> Option<usize> {
    (0..digits).find(|&d| image_component(d, l).to_bits() == v.to_bits())
}

/// The image code of shift `s` [m] for the periods `l` [m].
///
/// # Panics
/// If a component is not one of the shifts a cell stencil produces (a bug of the build).
#[inline]
fn image_code(s: [f64; 3], l: [f64; 3]) -> u8 {
    match (image_digit(s[0], l[0], 6), image_digit(s[1], l[1], 4), image_digit(s[2], l[2], 4)) {
        (Some(x), Some(y), Some(z)) => (x + 8 * y + 32 * z) as u8,
        _ => panic!("image shift {s:?} is not a lattice shift of the periods {l:?}"),
    }
}

/// z image n of an image code: the second grain is seen at z_j − L_z (n = −1) or z_j + L_z (n = +1).
#[inline]
fn code_z_image(code: usize) -> i8 {
    match (code >> 5) & 3 {
        1 => -1,
        2 => 1,
        _ => 0,
    }
}

impl VerletList {
    /// An empty list with the given skin \[m\].
    pub fn new(skin: f64) -> Self {
        VerletList { skin, first: Vec::new(), second: Vec::new(), image: Vec::new(), images: [[0.0; 3]; IMAGE_CODES], periods: [0.0; 3], sheared: false, reference: Vec::new(), builds: 0, grid: CellGrid::new(), max_index: 0, near: Vec::new(), near_reach2: Vec::new(), near_reference: Vec::new(), near_builds: 0, build_offset: 0.0, offset: 0.0, near_offset: 0.0, near_drift: f64::INFINITY, runs: Vec::new(), near_runs: Vec::new(), by_slot: BySlot::default() }
    }

    /// First particle index of each pair.
    #[inline]
    pub fn first(&self) -> &[u32] {
        &self.first
    }

    /// Second particle index of each pair (always > first).
    #[inline]
    pub fn second(&self) -> &[u32] {
        &self.second
    }

    /// Image code of each pair: its shift is `images()[image_index(code)]`.
    #[inline]
    pub fn image(&self) -> &[u8] {
        &self.image
    }

    /// Image shift \[m\] of each code at the current offset (see the module docs).
    #[inline]
    pub fn images(&self) -> &[[f64; 3]; IMAGE_CODES] {
        &self.images
    }

    /// Image shift \[m\] to add to x_first − x_second of pair `k`.
    #[inline]
    pub fn shift(&self, k: usize) -> [f64; 3] {
        self.images[image_index(self.image[k])]
    }

    /// z image n of pair `k`: the pair vector is to the image of the second grain displaced
    /// by n a3 = (nΔ, 0, nL_z) (Lees–Edwards; from the z digit of its image code); its
    /// velocity is offset by n γ̇ L_z along x. 0 for every pair of an unsheared build.
    #[inline]
    pub fn z_image(&self, k: usize) -> i8 {
        if self.sheared {
            code_z_image(image_index(self.image[k]))
        } else {
            0
        }
    }

    /// Lees–Edwards offset Δ \[m\] at the last build.
    pub fn build_offset(&self) -> f64 {
        self.build_offset
    }

    /// Lees–Edwards offset Δ \[m\] the shifts currently correspond to.
    pub fn offset(&self) -> f64 {
        self.offset
    }

    /// Set the x shifts of the pairs across the sheared boundary for the offset `delta` \[m\]:
    /// shift_x = lattice_x − nΔ. Cheap (the table of codes only); a no-op for unsheared builds.
    pub fn set_offset(&mut self, delta: f64) {
        self.offset = delta;
        self.fill_images();
    }

    /// The table of image shifts for the periods of the build and the current offset.
    fn fill_images(&mut self) {
        let l = self.periods;
        for (code, s) in self.images.iter_mut().enumerate() {
            let base = [image_component(code & 7, l[0]), image_component((code >> 3) & 3, l[1]), image_component((code >> 5) & 3, l[2])];
            // The expression of the build (lattice_x − nΔ, with n = 0 off the boundary), so
            // that the bits are those the pair was found with.
            let x = if self.sheared { base[0] - code_z_image(code) as f64 * self.offset } else { base[0] };
            *s = [x, base[1], base[2]];
        }
    }

    /// Squared displacement limit \[m²\] of the Verlet list when the offset will be `delta` \[m\]:
    /// ((skin − |Δ − Δ_build|)/2)², or −1 (always stale) when the image drift alone used the skin.
    #[inline]
    pub fn limit2_sheared(&self, delta: f64) -> f64 {
        let s = self.skin - (delta - self.build_offset).abs();
        if s > 0.0 {
            0.25 * s * s
        } else {
            -1.0
        }
    }

    /// As [`limit2_sheared`](Self::limit2_sheared) for the near list: ((s_near − |Δ − Δ_near|)/2)² or −1.
    #[inline]
    pub fn near_limit2_sheared(&self, delta: f64) -> f64 {
        let s = NEAR_FRACTION * self.skin - (delta - self.near_offset).abs();
        if s > 0.0 {
            0.25 * s * s
        } else {
            -1.0
        }
    }

    /// Number of listed pairs.
    pub fn len(&self) -> usize {
        self.first.len()
    }

    /// One past the largest particle index in the list (0 when empty); the list is valid for
    /// particle arrays at least this long.
    pub fn max_index(&self) -> usize {
        self.max_index
    }

    /// Whether no pair is listed.
    pub fn is_empty(&self) -> bool {
        self.first.is_empty()
    }

    /// Build the list from `positions` (n, 3) \[m\], which must be wrapped into the domain.
    ///
    /// # Errors
    /// When the interaction range reaches half of a period.
    pub fn build(&mut self, positions: &[[f64; 3]], radius: &[f64], kind: &[Kind], domain: &Domain) -> Result<()> {
        self.build_on(positions, radius, kind, domain, None)
    }

    /// [`VerletList::build`], with the unsheared pair search on `pool` when given (the same
    /// list, in the same order).
    ///
    /// # Errors
    /// When the interaction range reaches half of a period.
    pub fn build_on(&mut self, positions: &[[f64; 3]], radius: &[f64], kind: &[Kind], domain: &Domain, pool: Option<&rayon::ThreadPool>) -> Result<()> {
        self.bin(positions, radius, domain)?;
        self.first.clear();
        self.second.clear();
        self.image.clear();
        let delta = domain.shear_offset();
        self.build_offset = delta;
        self.offset = delta;
        self.periods = [domain.lx, domain.ly, domain.lz.unwrap_or(0.0)];
        self.sheared = domain.lees_edwards.is_some() && domain.lz.is_some();
        self.fill_images();
        if self.sheared {
            self.build_sheared(positions, radius, kind, delta);
        } else {
            self.build_plain(positions, radius, kind, pool);
        }
        self.max_index = self.second.iter().map(|&j| j as usize + 1).max().unwrap_or(0);
        crate::parallel::copy_on(pool, positions, &mut self.reference);
        // Until a near selection measures it against these positions.
        self.near_drift = f64::INFINITY;
        self.builds += 1;
        Ok(())
    }

    /// The particles in the order of the list's cells (see [`CellGrid::particles_by_cell`]),
    /// binned from `positions` (n, 3) \[m\], wrapped into the domain: the order that
    /// [`crate::system::System`] sorts the particles into. Leaves the list itself as it was
    /// until the next build.
    ///
    /// # Errors
    /// As [`VerletList::build`].
    pub fn cell_order(&mut self, positions: &[[f64; 3]], radius: &[f64], domain: &Domain) -> Result<&[u32]> {
        self.bin(positions, radius, domain)?;
        Ok(self.grid.particles_by_cell())
    }

    /// Bins `positions` into the grid of cells of edge ≥ 2 R_max + skin.
    fn bin(&mut self, positions: &[[f64; 3]], radius: &[f64], domain: &Domain) -> Result<()> {
        let r_max = radius.iter().cloned().fold(0.0, f64::max);
        let cutoff = 2.0 * r_max + self.skin;
        self.grid.build(positions, [Some(domain.lx), Some(domain.ly), domain.lz], cutoff)
    }

    fn build_sheared(&mut self, positions: &[[f64; 3]], radius: &[f64], kind: &[Kind], delta: f64) {
        for i in 0..positions.len() {
            let pi = positions[i];
            let ri = radius[i];
            let wi = kind[i].is_wall();
            let (first, second, image) = (&mut self.first, &mut self.second, &mut self.image);
            let (skin, periods) = (self.skin, self.periods);
            self.grid.for_each_sheared_candidate(i, pi[0], delta, |j, s, n| {
                // Full stencil: take each pair from its first particle only.
                if j <= i || (wi && kind[j].is_wall()) {
                    return;
                }
                let pj = positions[j];
                let sx = s[0] - n as f64 * delta;
                let d = [pi[0] - pj[0] + sx, pi[1] - pj[1] + s[1], pi[2] - pj[2] + s[2]];
                let reach = ri + radius[j] + skin;
                if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < reach * reach {
                    let code = image_code(s, periods);
                    // The z image is read back from the code (`z_image`).
                    assert_eq!(code_z_image(code as usize), n, "the z digit of the image code gives the z image");
                    first.push(i as u32);
                    second.push(j as u32);
                    image.push(code);
                }
            });
        }
    }

    /// The pairs from the half stencils, particle by particle ([`plain_rows`]); on the pool
    /// in runs of [`BUILD_CHUNK`] particles, joined in order: the same list.
    fn build_plain(&mut self, positions: &[[f64; 3]], radius: &[f64], kind: &[Kind], pool: Option<&rayon::ThreadPool>) {
        let n = positions.len();
        self.by_slot.fill(self.grid.particles_by_cell(), positions, radius, kind);
        let (grid, skin, periods, by_slot) = (&self.grid, self.skin, self.periods, &self.by_slot);
        match pool {
            Some(pool) if n > BUILD_CHUNK => {
                let runs = fill_runs(pool, n, &mut self.runs, |rows, run| {
                    run.0.clear();
                    run.1.clear();
                    run.2.clear();
                    plain_rows(grid, by_slot, positions, radius, kind, skin, periods, rows, &mut run.0, &mut run.1, &mut run.2);
                });
                crate::parallel::append_runs(Some(pool), runs, |r| &r.0[..], &mut self.first);
                crate::parallel::append_runs(Some(pool), runs, |r| &r.1[..], &mut self.second);
                crate::parallel::append_runs(Some(pool), runs, |r| &r.2[..], &mut self.image);
            }
            _ => plain_rows(grid, by_slot, positions, radius, kind, skin, periods, 0..n, &mut self.first, &mut self.second, &mut self.image),
        }
    }

    /// Indices (into the pairs) of the near pairs, increasing.
    #[inline]
    pub fn near(&self) -> &[u32] {
        &self.near
    }

    /// (R_i + R_j)² \[m²\] of each near pair, aligned with [`near`](Self::near): the radii at
    /// the near selection (radii do not change between list builds).
    #[inline]
    pub fn near_reach2(&self) -> &[f64] {
        &self.near_reach2
    }

    /// Positions at the last near-list selection (n, 3) \[m\].
    pub fn near_reference(&self) -> &[[f64; 3]] {
        &self.near_reference
    }

    /// Squared displacement \[m²\] since the near selection beyond which the near list must be
    /// selected again: (s_near/2)².
    #[inline]
    pub fn near_limit2(&self) -> f64 {
        let s = NEAR_FRACTION * self.skin;
        0.25 * s * s
    }

    /// Squared displacement \[m²\] since the build beyond which the list must be rebuilt: (skin/2)².
    #[inline]
    pub fn limit2(&self) -> f64 {
        0.25 * self.skin * self.skin
    }

    /// Select the near pairs at `positions` (n, 3) \[m\]: those closer than R_i + R_j + s_near
    /// and those with contact state (`delta_max[k] != 0`, aligned with the pairs).
    ///
    /// # Panics
    /// If `delta_max` is not aligned with the pairs or the arrays are shorter than the list needs.
    pub fn build_near(&mut self, positions: &[[f64; 3]], radius: &[f64], delta_max: &[f64]) {
        self.build_near_on(positions, radius, delta_max, None);
    }

    /// [`VerletList::build_near`], on `pool` when given, in runs of [`BUILD_CHUNK`] pairs
    /// joined in order (the same list).
    ///
    /// # Panics
    /// As [`VerletList::build_near`].
    pub fn build_near_on(&mut self, positions: &[[f64; 3]], radius: &[f64], delta_max: &[f64], pool: Option<&rayon::ThreadPool>) {
        let n = self.first.len();
        assert!(delta_max.len() == n && self.max_index <= positions.len() && self.max_index <= radius.len(), "near list: arrays do not match the pairs");
        let pairs = NearPairs { first: &self.first, second: &self.second, image: &self.image, images: &self.images, positions, radius, delta_max, s_near: NEAR_FRACTION * self.skin };
        self.near.clear();
        self.near_reach2.clear();
        match pool {
            Some(pool) if n > BUILD_CHUNK => {
                // SAFETY: the pair arrays and delta_max hold n pairs and every particle index is below max_index (asserted above).
                let runs = fill_runs(pool, n, &mut self.near_runs, |ks, run| unsafe { pairs.select(ks, &mut run.0, &mut run.1) });
                crate::parallel::append_runs(Some(pool), runs, |r| &r.0[..], &mut self.near);
                crate::parallel::append_runs(Some(pool), runs, |r| &r.1[..], &mut self.near_reach2);
            }
            // SAFETY: as above.
            _ => unsafe { pairs.select(0..n, &mut self.near, &mut self.near_reach2) },
        }
        crate::parallel::copy_on(pool, positions, &mut self.near_reference);
        self.near_offset = self.offset;
        self.near_builds += 1;
        // Lees–Edwards lists test against sheared limits every step: no bound to keep.
        self.near_drift = if !self.sheared && self.reference.len() == positions.len() {
            let d2 = positions.iter().zip(&self.reference).fold(0.0f64, |m, (p, r)| {
                let d = [p[0] - r[0], p[1] - r[1], p[2] - r[2]];
                m.max(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            });
            d2.sqrt()
        } else {
            f64::INFINITY
        };
    }

    /// Whether, until the next near selection, the list cannot need a rebuild while the near
    /// list does not (unsheared lists): a particle within s_near/2 of its position at the
    /// near selection, which was within δ of its position at the build, is within
    /// s_near/2 + δ of the latter, so with s_near/2 + δ below skin/2 (less 1e-9 of it, for
    /// the rounding of the computed distances) the test against the build's positions can
    /// wait until the near list is stale ([`crate::system::System`] then runs it, with
    /// [`needs_rebuild`](Self::needs_rebuild), and decides as if it had run every step). δ
    /// is taken at each near selection; it grows with the list's age, so this holds for
    /// most of a list's life and fails near its end.
    #[inline]
    pub fn near_bounds_list(&self) -> bool {
        self.near_drift + self.near_limit2().sqrt() <= (1.0 - 1e-9) * self.limit2().sqrt()
    }

    /// Whether some particle moved more than skin/2 since the last build (unsheared lists; with
    /// Lees–Edwards use [`limit2_sheared`](Self::limit2_sheared) as [`crate::system::System`] does).
    pub fn needs_rebuild(&self, positions: &[[f64; 3]]) -> bool {
        if self.reference.len() != positions.len() {
            return true;
        }
        let limit = 0.25 * self.skin * self.skin;
        positions.iter().zip(&self.reference).any(|(p, r)| {
            let d = [p[0] - r[0], p[1] - r[1], p[2] - r[2]];
            d[0] * d[0] + d[1] * d[1] + d[2] * d[2] > limit
        })
    }
}

/// Particles per task of the threaded [`VerletList::build`] (fixed, so that nothing depends on
/// the thread count).
pub const BUILD_CHUNK: usize = 2048;

/// Runs `fill(range, buffer)` on `pool` for the consecutive ranges of [`BUILD_CHUNK`] items
/// of 0..n, each into its own buffer of `runs` (grown as needed, then reused), and returns
/// those buffers in order, for the caller to join: the result does not depend on the threads.
fn fill_runs<'r, R: Default + Send>(pool: &rayon::ThreadPool, n: usize, runs: &'r mut Vec<R>, fill: impl Fn(std::ops::Range<usize>, &mut R) + Sync) -> &'r [R] {
    use rayon::prelude::*;
    let count = n.div_ceil(BUILD_CHUNK);
    if runs.len() < count {
        runs.resize_with(count, R::default);
    }
    pool.install(|| runs[..count].par_iter_mut().enumerate().for_each(|(c, run)| fill(c * BUILD_CHUNK..((c + 1) * BUILD_CHUNK).min(n), run)));
    &runs[..count]
}

/// Appends the pairs of the particles `rows` found in their half stencils: (i, j) with
/// |x_i − x_j + s| < R_i + R_j + skin, stored with first < second and the image code of s for
/// the `periods` [m]. The candidates come as runs of slots ([`CellGrid::half_runs`]), read from
/// `by_slot`; each run is tested four candidates at a time where the build targets AVX2
/// ([`avx2::run`]), else one at a time ([`run_scalar`]): the same pairs in the same order,
/// those of the loop over [`CellGrid::for_each_half_run`] (test
/// `plain_build_gives_the_pairs_of_the_cell_by_cell_loop`).
#[allow(clippy::too_many_arguments)]
fn plain_rows(grid: &CellGrid, by_slot: &BySlot, positions: &[[f64; 3]], radius: &[f64], kind: &[Kind], skin: f64, periods: [f64; 3], rows: std::ops::Range<usize>, first: &mut Vec<u32>, second: &mut Vec<u32>, image: &mut Vec<u8>) {
    assert!(first.len() == second.len() && first.len() == image.len(), "the pair arrays differ in length");
    let n = positions.len();
    let ids = grid.particles_by_cell();
    assert!(ids.len() == n && by_slot.x.len() == n && by_slot.wall.len() == n && radius.len() == n && kind.len() == n, "the grid and the slot arrays cover the particles");
    // The candidates of one run share their shift: classify it once per change.
    let zero = [0.0f64; 3];
    let mut last = (zero.map(f64::to_bits), image_code(zero, periods), image_code(zero.map(|v| -v), periods));
    let mut runs: Vec<SlotRun> = Vec::with_capacity(16);
    for i in rows {
        let this = Row { i: i as u32, position: positions[i], radius: radius[i], wall: kind[i].is_wall(), skin };
        grid.half_runs(i, &mut runs);
        for r in &runs {
            if r.shift.map(f64::to_bits) != last.0 {
                last = (r.shift.map(f64::to_bits), image_code(r.shift, periods), image_code(r.shift.map(|v| -v), periods));
            }
            // Room for every candidate and a whole vector's overhang.
            first.reserve(r.end - r.start + 4);
            second.reserve(r.end - r.start + 4);
            image.reserve(r.end - r.start + 4);
            let m = first.len();
            // SAFETY: the run's slots are < n = the length of `ids` and of every slot array
            // (asserted above), its ids are particle indices < n, and each output has room
            // for m + the run's length + 4 entries (reserved just above).
            let m = unsafe {
                let out = (first.as_mut_ptr(), second.as_mut_ptr(), image.as_mut_ptr());
                #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
                {
                    avx2::run(&this, r, (last.1, last.2), ids, by_slot, out, m)
                }
                #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
                {
                    run_scalar(&this, r, (last.1, last.2), ids, by_slot, out, m)
                }
            };
            // SAFETY: slots up to m were written above.
            unsafe {
                first.set_len(m);
                second.set_len(m);
                image.set_len(m);
            }
        }
    }
}

/// What one particle i brings to the test of its candidates: its index, position [m],
/// radius [m], whether it is a wall grain, and the skin [m].
struct Row {
    i: u32,
    position: [f64; 3],
    radius: f64,
    wall: bool,
    skin: f64,
}

/// The candidates of run `r` for particle `row`, one at a time (i itself is never among them:
/// its own cell's run starts after it, and no other cell of the half stencil is its own cell
/// through an image, as a grid has at least two cells on a periodic axis and the stencil
/// does not leave an open axis of one cell), written from pair slot `m` on
/// (the codes of the run's shift and of its negation in `codes`); returns the new fill.
/// Branch-free: every candidate is written, and the fill advances only for those kept (about
/// one in four, and unpredictable).
///
/// # Safety
/// As in [`plain_rows`]: the run's slots index `ids` and `by_slot`, and the outputs have room
/// for m + the run's length entries.
#[cfg_attr(all(target_arch = "x86_64", target_feature = "avx2"), allow(dead_code))]
#[inline(always)]
unsafe fn run_scalar(row: &Row, r: &SlotRun, codes: (u8, u8), ids: &[u32], by_slot: &BySlot, out: (*mut u32, *mut u32, *mut u8), mut m: usize) -> usize {
    let (pi, s, i) = (row.position, r.shift, row.i);
    for slot in r.start..r.end {
        let j = *ids.get_unchecked(slot);
        let pj = [*by_slot.x.get_unchecked(slot), *by_slot.y.get_unchecked(slot), *by_slot.z.get_unchecked(slot)];
        let d = [pi[0] - pj[0] + s[0], pi[1] - pj[1] + s[1], pi[2] - pj[2] + s[2]];
        let reach = row.radius + *by_slot.radius.get_unchecked(slot) + row.skin;
        let candidate = !(row.wall & (*by_slot.wall.get_unchecked(slot) != 0));
        let keep = candidate & (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < reach * reach);
        // Keep first < second; the image shift changes sign with the order.
        let (lo, hi, code) = if i < j { (i, j, codes.0) } else { (j, i, codes.1) };
        *out.0.add(m) = lo;
        *out.1.add(m) = hi;
        *out.2.add(m) = code;
        m += keep as usize;
    }
    m
}

/// The AVX2 form of [`run_scalar`]: four slots at a time, the last ones of a run masked (the
/// loads too: a run may end the arrays), with the scalar operations in their order
/// ((x_i − x_j) + s, then (dx² + dy²) + dz² against ((R_i + R_j) + skin)²); the kept pairs'
/// (lo, hi, code) are packed to the front and stored whole (the caller leaves room for the
/// overhang).
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
mod avx2 {
    use super::{BySlot, Row, SlotRun};
    use crate::simd::pack32;
    use std::arch::x86_64::*;

    /// See [`super::run_scalar`].
    ///
    /// # Safety
    /// As for [`super::run_scalar`], with room for 4 more entries in each output.
    #[inline(always)]
    pub(super) unsafe fn run(row: &Row, r: &SlotRun, codes: (u8, u8), ids: &[u32], by_slot: &BySlot, out: (*mut u32, *mut u32, *mut u8), mut m: usize) -> usize {
        let [x0, y0, z0] = row.position.map(|v| _mm256_set1_pd(v));
        let [sx, sy, sz] = r.shift.map(|v| _mm256_set1_pd(v));
        let (ri, skin) = (_mm256_set1_pd(row.radius), _mm256_set1_pd(row.skin));
        // Unsigned i < j as a signed compare of both with the sign bit flipped.
        let flip = _mm_set1_epi32(i32::MIN);
        let vi = _mm_set1_epi32(row.i as i32);
        let vi_flipped = _mm_xor_si128(vi, flip);
        let wall_i = _mm_set1_epi32(if row.wall { -1 } else { 0 });
        let (forward, backward) = (_mm_set1_epi32(codes.0 as i32), _mm_set1_epi32(codes.1 as i32));
        let lanes = _mm_setr_epi32(0, 1, 2, 3);
        // The low byte of each 32-bit lane, to the front.
        let low_bytes = _mm_setr_epi8(0, 4, 8, 12, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1);
        let (x, y, z, radius, wall) = (by_slot.x.as_ptr(), by_slot.y.as_ptr(), by_slot.z.as_ptr(), by_slot.radius.as_ptr(), by_slot.wall.as_ptr());
        let mut k = r.start;
        while k < r.end {
            let valid = _mm_cmpgt_epi32(_mm_set1_epi32((r.end - k) as i32), lanes);
            let valid64 = _mm256_cvtepi32_epi64(valid);
            let j = _mm_maskload_epi32(ids.as_ptr().add(k) as *const i32, valid);
            let dx = _mm256_add_pd(_mm256_sub_pd(x0, _mm256_maskload_pd(x.add(k), valid64)), sx);
            let dy = _mm256_add_pd(_mm256_sub_pd(y0, _mm256_maskload_pd(y.add(k), valid64)), sy);
            let dz = _mm256_add_pd(_mm256_sub_pd(z0, _mm256_maskload_pd(z.add(k), valid64)), sz);
            let r2 = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)), _mm256_mul_pd(dz, dz));
            let reach = _mm256_add_pd(_mm256_add_pd(ri, _mm256_maskload_pd(radius.add(k), valid64)), skin);
            let near = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(r2, _mm256_mul_pd(reach, reach)));
            let wall_j = _mm_maskload_epi32(wall.add(k) as *const i32, valid);
            let candidate = _mm_andnot_si128(_mm_and_si128(wall_i, wall_j), valid);
            let keep = (near & _mm_movemask_ps(_mm_castsi128_ps(candidate))) as usize;
            let after = _mm_cmpgt_epi32(_mm_xor_si128(j, flip), vi_flipped);
            let (lo, hi) = (_mm_min_epu32(vi, j), _mm_max_epu32(vi, j));
            let code = _mm_blendv_epi8(backward, forward, after);
            _mm_storeu_si128(out.0.add(m) as *mut __m128i, pack32(lo, keep));
            _mm_storeu_si128(out.1.add(m) as *mut __m128i, pack32(hi, keep));
            let bytes = _mm_shuffle_epi8(pack32(code, keep), low_bytes);
            std::ptr::write_unaligned(out.2.add(m) as *mut i32, _mm_cvtsi128_si32(bytes));
            m += keep.count_ones() as usize;
            k += 4;
        }
        m
    }
}

/// All pairs (i < j, not both walls) with |minimum-image separation| < R_i + R_j + skin, by
/// brute force over all pairs. The oracle for tests of [`VerletList`].
pub fn brute_force_pairs(positions: &[[f64; 3]], radius: &[f64], kind: &[Kind], domain: &Domain, skin: f64) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for i in 0..positions.len() {
        for j in i + 1..positions.len() {
            if kind[i].is_wall() && kind[j].is_wall() {
                continue;
            }
            let mut d = [0.0; 3];
            for a in 0..3 {
                d[a] = positions[i][a] - positions[j][a];
            }
            let s = domain.minimum_image_shift(d);
            let r2: f64 = (0..3).map(|a| (d[a] + s[a]) * (d[a] + s[a])).sum();
            let reach = radius[i] + radius[j] + skin;
            if r2 < reach * reach {
                out.push((i as u32, j as u32));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The build as it ran before the runs of slots: particle by particle, cell by cell
    /// through [`CellGrid::for_each_half_run`], one candidate at a time from the particle
    /// arrays. The oracle of the pair order.
    fn cell_by_cell_pairs(grid: &CellGrid, positions: &[[f64; 3]], radius: &[f64], kind: &[Kind], skin: f64, periods: [f64; 3]) -> (Vec<u32>, Vec<u32>, Vec<u8>) {
        let (mut first, mut second, mut image) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..positions.len() {
            let (pi, ri, wi) = (positions[i], radius[i], kind[i].is_wall());
            grid.for_each_half_run(i, |js, s, own| {
                for &j in js {
                    let ju = j as usize;
                    let pj = positions[ju];
                    let d = [pi[0] - pj[0] + s[0], pi[1] - pj[1] + s[1], pi[2] - pj[2] + s[2]];
                    let reach = ri + radius[ju] + skin;
                    if ju != i && !(wi && kind[ju].is_wall()) && (!own || ju > i) && d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < reach * reach {
                        let (lo, hi, code) = if i < ju { (i as u32, j, image_code(s, periods)) } else { (j, i as u32, image_code(s.map(|v| -v), periods)) };
                        first.push(lo);
                        second.push(hi);
                        image.push(code);
                    }
                }
            });
        }
        (first, second, image)
    }

    /// The plain build (runs of slots, four candidates at a time on AVX2 hosts) gives the
    /// pairs of the cell-by-cell loop in the same order with the same image codes: dense
    /// polydisperse beds with wall grains, slab and fully periodic, boxes down to two cells
    /// on an axis (a cell seen twice through two images), sparse beds (empty cells between
    /// two runs of different shifts, which must not be joined), serial and on a pool.
    #[test]
    fn plain_build_gives_the_pairs_of_the_cell_by_cell_loop() {
        use rand::{Rng, SeedableRng};
        let r = 5e-4;
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let mut checked = 0;
        for seed in 0..6u64 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            for &(lx, ly, h, n, periodic) in &[(20.0, 20.0, 19.0, 1200, false), (9.0, 5.5, 7.0, 150, false), (5.5, 5.5, 5.5, 60, true), (14.0, 11.0, 12.0, 600, true), (64.0, 64.0, 16.0, 2 * BUILD_CHUNK + 300, false), (14.0, 11.0, 7.5, 45, true), (12.0, 9.0, 10.0, 30, false)] {
                let (lx, ly, h) = (lx * r, ly * r, h * r);
                let mut positions: Vec<[f64; 3]> = (0..n).map(|_| [rng.gen::<f64>() * lx, rng.gen::<f64>() * ly, rng.gen::<f64>() * h]).collect();
                let mut radius: Vec<f64> = (0..n).map(|_| r * (0.9 + 0.2 * rng.gen::<f64>())).collect();
                let mut kind = vec![Kind::Free; n];
                if !periodic {
                    for w in 0..n / 6 {
                        positions.push([rng.gen::<f64>() * lx, rng.gen::<f64>() * ly, if w % 2 == 0 { 0.0 } else { h }]);
                        radius.push(r);
                        kind.push(if w % 2 == 0 { Kind::WallBottom } else { Kind::WallTop });
                    }
                }
                // Some at the periodic faces, so that shifts of −0.0 and ±L occur.
                for p in positions.iter_mut().take(6) {
                    p[0] = if rng.gen::<bool>() { 0.0 } else { lx * (1.0 - 1e-12) };
                }
                let domain = if periodic { Domain::periodic(lx, ly, h).unwrap() } else { Domain::slab(lx, ly, [0.0, h]).unwrap() };
                let skin = 0.2 * r;
                for threads in [None, Some(&pool)] {
                    let mut list = VerletList::new(skin);
                    list.build_on(&positions, &radius, &kind, &domain, threads).unwrap();
                    let (first, second, image) = cell_by_cell_pairs(&list.grid, &positions, &radius, &kind, skin, list.periods);
                    assert!(if n >= 60 { first.len() > n } else { !first.is_empty() }, "{} pairs of {n} grains", first.len());
                    assert_eq!(list.first(), &first[..], "seed {seed}, box {lx} × {ly} × {h}, threads {}", threads.is_some());
                    assert_eq!(list.second(), &second[..]);
                    assert_eq!(list.image(), &image[..]);
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 84);
    }

    /// Every shift a build can store comes back from its code with the same bits (the sign of
    /// a zero included), for open and periodic axes, and the z image follows the z digit.
    #[test]
    fn image_codes_give_back_the_bits_of_the_shift() {
        for periods in [[3.1e-3, 2.7e-3, 0.0], [3.1e-3, 2.7e-3, 1.9e-2], [1.0, 0.1, 0.3]] {
            let mut list = VerletList::new(1e-4);
            list.periods = periods;
            list.fill_images();
            let xs = [0.0, -0.0, periods[0], -periods[0], 2.0 * periods[0], -2.0 * periods[0]];
            let yz = |l: f64| [0.0, -0.0, l, -l];
            for x in xs {
                for y in yz(periods[1]) {
                    for z in yz(periods[2]) {
                        let s = [x, y, z];
                        let code = image_code(s, periods);
                        assert_eq!(list.images()[image_index(code)].map(f64::to_bits), s.map(f64::to_bits), "{s:?} → code {code}");
                    }
                }
            }
        }
        assert_eq!(code_z_image(image_code([0.0, 0.0, 2.0], [1.0, 1.0, 2.0]) as usize), -1);
        assert_eq!(code_z_image(image_code([0.0, 0.0, -2.0], [1.0, 1.0, 2.0]) as usize), 1);
    }

    /// A sheared table holds lattice_x − nΔ, the expression the build and the old per-pair
    /// update used, bit for bit.
    #[test]
    fn sheared_image_codes_follow_the_offset() {
        let (l, delta) = ([3.1e-3, 2.7e-3, 1.9e-2], 1.234567e-3);
        let mut list = VerletList::new(1e-4);
        list.periods = l;
        list.sheared = true;
        list.set_offset(delta);
        for (s, n) in [([l[0], 0.0, l[2]], -1i8), ([-2.0 * l[0], l[1], -l[2]], 1), ([0.0, -l[1], 0.0], 0)] {
            let code = image_code(s, l);
            assert_eq!(code_z_image(code as usize), n);
            let want = [s[0] - n as f64 * delta, s[1], s[2]];
            assert_eq!(list.images()[image_index(code)].map(f64::to_bits), want.map(f64::to_bits));
        }
    }

    #[test]
    #[should_panic(expected = "not a lattice shift")]
    fn a_shift_off_the_lattice_is_a_bug() {
        image_code([0.5e-3, 0.0, 0.0], [3.1e-3, 2.7e-3, 0.0]);
    }
}
