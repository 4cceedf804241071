//! Contact forces between touching grains: one law per file, one pair loop for all of them.
//!
//! For a listed pair (i, j) with separation r_ij = x_i − x_j (minimum image), unit normal
//! n̂ = r_ij/|r_ij| and overlap δ = R_i + R_j − |r_ij| > 0:
//!
//! ```text
//! F_i = F_n n̂ + F_t,        F_j = −F_i
//! v_c = v_i − v_j − (l_i ω_i + l_j ω_j) × n̂,   v_t = v_c − (v_c·n̂) n̂
//! τ_i = −l_i n̂ × F_t,        τ_j = −l_j n̂ × F_t
//! ```
//!
//! F_n comes from the normal law ([`walton_braun`]); F_t from a tangential law ([`haff_werner`]
//! by default, [`cundall_strack`] as an option). The lever arms l = R − δ/2 put the contact point
//! at the centre of the overlap, so that l_i + l_j = |r_ij|: with this choice total angular
//! momentum (orbital plus spin) is conserved exactly, where the common l = R leaves an O(δ/R)
//! error. Wall grains enter with their prescribed velocity and no spin.
//!
//! Per-contact state (δ_max, and ξ for Cundall–Strack) is stored per listed pair and carried
//! over neighbor-list rebuilds by the pair of stable ids ([`ContactHistory::carry_over`]).

pub mod cundall_strack;
pub mod haff_werner;
pub mod lanes;
pub mod owner_scatter;
pub mod walton_braun;

pub use cundall_strack::CundallStrack;
pub use haff_werner::HaffWerner;
pub use walton_braun::WaltonBraun;

use crate::neighbor::verlet_list::image_index;
use crate::neighbor::VerletList;
use crate::state::ParticleState;

/// A tangential force law. Implementations are small `Copy` structs; the pair loop is generic
/// over them so the law inlines into the loop (no dynamic dispatch per pair).
pub trait TangentialLaw: Copy + Send + Sync {
    /// Tangential force on grain i \[N\] for tangential contact velocity `v_t` [m/s], normal force
    /// `f_n` \[N\], unit normal `normal`, spring state `xi` \[m\], whether one partner is a wall
    /// grain, and the time step `dt` \[s\].
    fn force(&self, v_t: [f64; 3], f_n: f64, normal: [f64; 3], xi: &mut [f64; 3], wall_pair: bool, dt: f64) -> [f64; 3];

    /// Whether [`force`](Self::force) reads or writes `xi` (if not, the lane kernel leaves
    /// the springs in memory alone).
    const SPRING: bool = true;

    /// [`force`](Self::force) for the lanes of `lanes::evaluate_lanes`: `v_t` [m/s], `f_n`
    /// \[N\], `normal` and `wall_pair` per lane, `xi` \[m\] the lanes' springs (in and out),
    /// `active` the lanes to evaluate. Returns F_t \[N\] per lane (unspecified where inactive).
    /// Override it with a form that vectorizes, giving the same bits lane by lane.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn force_lanes(&self, v_t: &[lanes::Lanes; 3], f_n: &lanes::Lanes, normal: &[lanes::Lanes; 3], xi: &mut [[f64; 3]; lanes::LANES], wall_pair: &[bool; lanes::LANES], active: &[bool; lanes::LANES], dt: f64) -> [lanes::Lanes; 3] {
        let mut out = [[0.0; lanes::LANES]; 3];
        for l in 0..lanes::LANES {
            if active[l] {
                let f = self.force([v_t[0][l], v_t[1][l], v_t[2][l]], f_n[l], [normal[0][l], normal[1][l], normal[2][l]], &mut xi[l], wall_pair[l], dt);
                for a in 0..3 {
                    out[a][l] = f[a];
                }
            }
        }
        out
    }
}

/// The tangential law in use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Friction {
    /// Haff–Werner kinetic friction (default).
    HaffWerner(HaffWerner),
    /// Cundall–Strack spring with a Coulomb limit.
    CundallStrack(CundallStrack),
}

/// The full contact model: normal law plus tangential law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactModel {
    /// Normal force law.
    pub normal: WaltonBraun,
    /// Tangential force law.
    pub friction: Friction,
}

/// Per-pair contact state, aligned with the pairs of a [`VerletList`].
#[derive(Debug, Clone, Default)]
pub struct ContactHistory {
    /// Largest overlap of the current contact \[m\]; zero when the pair is not in contact.
    pub delta_max: Vec<f64>,
    /// Tangential spring \[m\] (Cundall–Strack only; zero otherwise).
    pub xi: Vec<[f64; 3]>,
    /// The stashed contacts (pair key, δ_max, ξ), sorted by key.
    carried: Vec<(u64, f64, [f64; 3])>,
    /// `carried[by_low_id[a]..by_low_id[a + 1]]` are the stashed contacts whose lower id is a
    /// (empty when the ids are too sparse for a table, see [`ContactHistory::index_carried`]).
    by_low_id: Vec<u32>,
}

/// Key of an unordered pair of stable ids.
#[inline]
pub fn pair_key(a: u32, b: u32) -> u64 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    ((lo as u64) << 32) | hi as u64
}

impl ContactHistory {
    /// Remember the active contacts of `list` (by stable `ids`) before the list is rebuilt.
    pub fn stash(&mut self, list: &VerletList, ids: &[u32]) {
        self.stash_on(list, ids, None);
    }

    /// [`stash`](Self::stash), sorting on `pool` (the keys are distinct, so the order is the
    /// same).
    pub fn stash_on(&mut self, list: &VerletList, ids: &[u32], pool: Option<&rayon::ThreadPool>) {
        use rayon::prelude::*;
        self.carried.clear();
        for k in 0..list.len() {
            if self.delta_max[k] > 0.0 {
                let key = pair_key(ids[list.first()[k] as usize], ids[list.second()[k] as usize]);
                self.carried.push((key, self.delta_max[k], self.xi[k]));
            }
        }
        match pool {
            Some(pool) => pool.install(|| self.carried.par_sort_unstable_by_key(|c| c.0)),
            None => self.carried.sort_unstable_by_key(|c| c.0),
        }
        self.index_carried(ids);
    }

    /// Sets `by_low_id`, the start of each lower id's contacts in the sorted `carried`, so
    /// that a lookup scans the few contacts of one grain instead of bisecting all of them: at
    /// 10⁵ grains the bisection (~18 dependent loads per listed pair, most of them misses)
    /// took 8.6 % of the mechanics step's samples, the table takes 1.5 % (`perf record`).
    /// Left empty, for the bisection, when the ids reach beyond 4 n + 1024 (a table that
    /// large would cost more than it saves).
    fn index_carried(&mut self, ids: &[u32]) {
        self.by_low_id.clear();
        let Some(&max_id) = ids.iter().max() else { return };
        let table = max_id as usize + 2;
        if table > 4 * ids.len() + 1024 || self.carried.len() >= u32::MAX as usize {
            return;
        }
        // A restored contact may name an id that is not here: the bisection then.
        if self.carried.last().is_some_and(|c| (c.0 >> 32) > max_id as u64) {
            return;
        }
        self.by_low_id.resize(table, 0);
        // Counts per lower id, then their running sum: by_low_id[a] = #contacts with lower id < a.
        for c in &self.carried {
            self.by_low_id[(c.0 >> 32) as usize + 1] += 1;
        }
        for a in 1..table {
            self.by_low_id[a] += self.by_low_id[a - 1];
        }
    }

    /// The stashed (δ_max, ξ) of the pair with key `key`, or zeros: the same answer from the
    /// table or the bisection.
    #[inline]
    fn carried_state(carried: &[(u64, f64, [f64; 3])], by_low_id: &[u32], key: u64) -> (f64, [f64; 3]) {
        let found = if by_low_id.is_empty() {
            carried.binary_search_by_key(&key, |c| c.0).ok()
        } else if let (Some(&start), Some(&end)) = (by_low_id.get((key >> 32) as usize), by_low_id.get((key >> 32) as usize + 1)) {
            let (start, end) = (start as usize, end as usize);
            carried[start..end].iter().position(|c| c.0 == key).map(|p| start + p)
        } else {
            None
        };
        match found {
            Some(p) => (carried[p].1, carried[p].2),
            None => (0.0, [0.0; 3]),
        }
    }

    /// Align the state with the rebuilt `list`, restoring the contacts saved by [`stash`](Self::stash).
    pub fn carry_over(&mut self, list: &VerletList, ids: &[u32]) {
        self.carry_over_on(list, ids, None);
    }

    /// [`carry_over`](Self::carry_over), the pairs in fixed chunks on `pool` (each pair's
    /// state is looked up on its own: the same result).
    pub fn carry_over_on(&mut self, list: &VerletList, ids: &[u32], pool: Option<&rayon::ThreadPool>) {
        use rayon::prelude::*;
        // Every value is set below, so the arrays are not cleared first (at 10⁵ grains a
        // serial clear was a twentieth of a rebuild on two threads).
        self.delta_max.resize(list.len(), 0.0);
        self.xi.resize(list.len(), [0.0; 3]);
        let (first, second, carried, by_low_id) = (list.first(), list.second(), &self.carried[..], &self.by_low_id[..]);
        let look_up = |lo: usize, dm: &mut [f64], xi: &mut [[f64; 3]]| {
            for (k, (d, x)) in dm.iter_mut().zip(xi.iter_mut()).enumerate() {
                let key = pair_key(ids[first[lo + k] as usize], ids[second[lo + k] as usize]);
                (*d, *x) = Self::carried_state(carried, by_low_id, key);
            }
        };
        match pool {
            Some(pool) => pool.install(|| self.delta_max.par_chunks_mut(CARRY_CHUNK).zip(self.xi.par_chunks_mut(CARRY_CHUNK)).enumerate().for_each(|(c, (d, x))| look_up(c * CARRY_CHUNK, d, x))),
            None => look_up(0, &mut self.delta_max, &mut self.xi),
        }
    }

    /// Active contacts as (id_a, id_b, δ_max \[m\], ξ \[m\]) in pair order.
    pub fn active(&self, list: &VerletList, ids: &[u32]) -> Vec<(u32, u32, f64, [f64; 3])> {
        (0..list.len())
            .filter(|&k| self.delta_max[k] > 0.0)
            .map(|k| (ids[list.first()[k] as usize], ids[list.second()[k] as usize], self.delta_max[k], self.xi[k]))
            .collect()
    }

    /// Replace the state by explicit contacts (id_a, id_b, δ_max, ξ), e.g. from a checkpoint.
    pub fn restore(&mut self, list: &VerletList, ids: &[u32], contacts: &[(u32, u32, f64, [f64; 3])]) {
        self.carried.clear();
        self.carried.extend(contacts.iter().map(|c| (pair_key(c.0, c.1), c.2, c.3)));
        self.carried.sort_unstable_by_key(|c| c.0);
        self.index_carried(ids);
        self.carry_over(list, ids);
    }
}

/// Force on the first grain and the torques of one pair in contact: 64 bytes, since the
/// threaded pair loop stores one per touching pair (`owner_scatter`).
#[derive(Debug, Clone, Copy, Default)]
pub struct PairForce {
    /// Force on the first grain \[N\] (the second gets its negative).
    pub force: [f64; 3],
    /// n × F_t \[N\], the factor the two torques share.
    pub n_cross_ft: [f64; 3],
    /// Lever arms [l_i, l_j] = R − δ/2 of the two grains \[m\]; NaN in [`PairForce::APART`].
    pub lever: [f64; 2],
}

impl PairForce {
    /// The result slot of a pair found apart (the threaded loop's stand-in for `None`).
    pub const APART: PairForce = PairForce { force: [0.0; 3], n_cross_ft: [0.0; 3], lever: [f64::NAN; 2] };

    /// Whether this is [`PairForce::APART`].
    #[inline(always)]
    pub fn is_apart(&self) -> bool {
        self.lever[0].is_nan()
    }

    /// Torque on the first grain, −l_i n × F_t [N m].
    #[inline(always)]
    pub fn torque_first(&self) -> [f64; 3] {
        let l = -self.lever[0];
        [l * self.n_cross_ft[0], l * self.n_cross_ft[1], l * self.n_cross_ft[2]]
    }

    /// Torque on the second grain, −l_j n × F_t [N m].
    #[inline(always)]
    pub fn torque_second(&self) -> [f64; 3] {
        let l = -self.lever[1];
        [l * self.n_cross_ft[0], l * self.n_cross_ft[1], l * self.n_cross_ft[2]]
    }
}

#[inline(always)]
pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Indices of the listed pairs that overlap, in pair order, into `out`; clears the state of
/// pairs that have separated. Only the near pairs of the list are tested (the others cannot
/// touch while the near list is valid, see [`VerletList::build_near`]). Written without
/// data-dependent branches in the common case, since only about one near pair in 1.5 touches
/// and a mispredicted branch costs more than the test.
///
/// With a `pool`, runs of [`TOUCH_CHUNK`] near pairs go to its threads, each into one of the
/// reused buffers `runs`, which are then joined in order: the same indices and the same state
/// as without threads (each pair's test is its own).
pub fn find_touching(list: &VerletList, state: &ParticleState, history: &mut ContactHistory, out: &mut Vec<u32>, pool: Option<&rayon::ThreadPool>, runs: &mut Vec<Vec<u32>>) {
    use rayon::prelude::*;
    let (near, reach2) = (list.near(), list.near_reach2());
    let n = list.len();
    let pos = &state.position[..];
    let (first, second, image) = (&list.first()[..n], &list.second()[..n], &list.image()[..n]);
    assert!(list.max_index() <= pos.len(), "neighbor list does not match the particle arrays");
    assert!(near.last().is_none_or(|&k| (k as usize) < n) && reach2.len() == near.len(), "near list does not match the pairs");
    let pairs = PairArrays { first, second, image, images: list.images(), pos, prefetch: pos.len() >= lanes::PREFETCH_MIN_PARTICLES };
    let history = SharedHistory::new(history, n);
    out.clear();
    match pool {
        Some(pool) if near.len() > TOUCH_CHUNK => {
            let n_runs = near.len().div_ceil(TOUCH_CHUNK);
            if runs.len() < n_runs {
                runs.resize_with(n_runs, Vec::new);
            }
            pool.install(|| {
                runs[..n_runs].par_iter_mut().zip(near.par_chunks(TOUCH_CHUNK).zip(reach2.par_chunks(TOUCH_CHUNK))).for_each(|(run, (ks, r2))| {
                    // SAFETY: near is strictly increasing, so the runs touch disjoint pair
                    // states, all below n (asserted above).
                    unsafe { touching_run(&pairs, ks, r2, history, run) };
                });
            });
            crate::parallel::append_runs(Some(pool), &runs[..n_runs], |r| &r[..], out);
        }
        // SAFETY: the views come from exclusive borrows of length n > every k (asserted above).
        _ => unsafe { touching_run(&pairs, near, reach2, history, out) },
    }
}

/// Pairs per task of the threaded [`ContactHistory::carry_over_on`].
const CARRY_CHUNK: usize = 8192;

/// Near pairs per task of the threaded [`find_touching`] (fixed, so that the split does not
/// depend on the thread count).
pub const TOUCH_CHUNK: usize = 1024;

struct PairArrays<'a> {
    first: &'a [u32],
    second: &'a [u32],
    image: &'a [u8],
    images: &'a [[f64; 3]; crate::neighbor::verlet_list::IMAGE_CODES],
    pos: &'a [[f64; 3]],
    /// Whether to ask the cache for the pairs [`TOUCH_PREFETCH_AHEAD`] ahead (the grains
    /// outgrow L2, see [`lanes::PREFETCH_MIN_PARTICLES`]).
    prefetch: bool,
}

/// How many near pairs ahead the touching test asks the cache for the two grains' positions
/// and the pair's δ_max. Mechanics at N = 10⁵, one thread (`perf record` of `chargedem bench
/// --n 100000 --steps 600`, three pairs of runs): the test's samples fell from 0.26–0.28 of
/// the pair loop's to 0.19–0.22, the contact stage by ~10 %; 32 ahead gave the same.
const TOUCH_PREFETCH_AHEAD: usize = 16;

/// Raw views of the pair states δ_max and ξ of the first `len` pairs, shared by the tasks of
/// the threaded passes ([`find_touching`], the pair loop of `System`), each of which writes
/// only its own pairs.
#[derive(Clone, Copy)]
pub(crate) struct SharedHistory {
    delta_max: *mut f64,
    xi: *mut [f64; 3],
    len: usize,
}

impl SharedHistory {
    /// Views of the first `len` pair states of `history` (panics if it holds fewer).
    pub(crate) fn new(history: &mut ContactHistory, len: usize) -> SharedHistory {
        let (dm, xi) = (&mut history.delta_max[..len], &mut history.xi[..len]);
        SharedHistory { delta_max: dm.as_mut_ptr(), xi: xi.as_mut_ptr(), len }
    }

    /// δ_max and ξ of pair `k` (checked against the length).
    ///
    /// # Safety
    /// No other reference to the state of pair `k` may be live, and the `ContactHistory` the
    /// views come from must outlive them unmoved.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn pair(&self, k: usize) -> (&mut f64, &mut [f64; 3]) {
        assert!(k < self.len, "pair {k} outside the contact history ({})", self.len);
        (&mut *self.delta_max.add(k), &mut *self.xi.add(k))
    }

    /// Asks the cache for δ_max of pair `k` (a hint: reads nothing; ignored past the end).
    #[inline(always)]
    pub(crate) fn prefetch(&self, k: usize) {
        #[cfg(target_arch = "x86_64")]
        if k < self.len {
            // SAFETY: in bounds (checked), and a prefetch reads nothing.
            unsafe { std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(self.delta_max.add(k) as *const i8) };
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = k;
    }
}
// SAFETY: the tasks write disjoint elements (see the users of SharedHistory::pair).
unsafe impl Send for SharedHistory {}
unsafe impl Sync for SharedHistory {}

/// The test of [`find_touching`] for the near pairs `ks` (their contact distances² `reach2`,
/// aligned), appending the touching ones to `out` (cleared first): four at a time with AVX2,
/// the rest one by one, with the same result.
///
/// # Safety
/// Every k in `ks` indexes the pair arrays and the history views, `reach2` is as long as
/// `ks`, and no other thread accesses the history of these pairs meanwhile.
#[inline(always)]
unsafe fn touching_run(p: &PairArrays, ks: &[u32], reach2: &[f64], h: SharedHistory, out: &mut Vec<u32>) {
    out.clear();
    out.reserve(ks.len());
    let dst = out.as_mut_ptr();
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    let (count, done) = avx2::touching(p, ks, reach2, h, dst);
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    let (count, done) = (0, 0);
    let count = touching_scalar(p, &ks[done..], &reach2[done..], h, dst, count);
    // SAFETY: the first `count` slots were written above.
    out.set_len(count);
}

/// The scalar form of [`touching_run`]'s test, for the pairs `ks` (contact distances² `reach2`,
/// aligned): writes the touching ones to `dst` from slot `count` on and returns the new count.
///
/// # Safety
/// As for [`touching_run`]; `dst` has room for `count + ks.len()` slots.
#[inline(always)]
unsafe fn touching_scalar(p: &PairArrays, ks: &[u32], reach2: &[f64], h: SharedHistory, dst: *mut u32, mut count: usize) -> usize {
    for (c, &k) in ks.iter().enumerate() {
        let k = k as usize;
        // SAFETY: k is a valid pair (caller) and its particle indices are below max_index() <=
        // pos.len() (asserted by find_touching).
        let (i, j) = (*p.first.get_unchecked(k) as usize, *p.second.get_unchecked(k) as usize);
        let s = p.images[image_index(*p.image.get_unchecked(k))];
        let (pi, pj) = (*p.pos.get_unchecked(i), *p.pos.get_unchecked(j));
        let d = [pi[0] - pj[0] + s[0], pi[1] - pj[1] + s[1], pi[2] - pj[2] + s[2]];
        let touching = d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < *reach2.get_unchecked(c);
        // SAFETY: count <= number of pairs seen so far <= capacity.
        *dst.add(count) = k as u32;
        count += touching as usize;
        let (dm, xi) = h.pair(k);
        // One branch, taken only when a contact has just ended. Written on the bits, through
        // black_box, because the compiler otherwise splits `!touching && state` into two
        // branches, one of them on whether the pair has state: as unpredictable as the test.
        let apart = std::hint::black_box(0u64.wrapping_sub((!touching) as u64));
        if dm.to_bits() & apart != 0 {
            *dm = 0.0;
            *xi = [0.0; 3];
        }
    }
    count
}

/// The AVX2 form of the touching test: four near pairs at a time, with the operations of
/// [`touching_scalar`] in its order, so the same pairs and the same resets.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
mod avx2 {
    use super::{PairArrays, SharedHistory};
    use crate::simd::{pack32, separation2_of_four};
    use std::arch::x86_64::*;

    /// The pairs of `ks` four at a time (the rest is left to the scalar form): returns the
    /// number written to `dst` and the number of pairs tested.
    ///
    /// r² as [`separation2_of_four`] forms it, the scalar r² bit for bit. The contact state
    /// of the four is read as bits (a −0.0 has state, as in the scalar test) and reset where
    /// a pair with state no longer touches.
    ///
    /// # Safety
    /// As for [`super::touching_run`]; `dst` has room for `ks.len()` slots.
    #[inline(always)]
    pub(super) unsafe fn touching(p: &PairArrays, ks: &[u32], reach2: &[f64], h: SharedHistory, dst: *mut u32) -> (usize, usize) {
        let mut count = 0;
        let mut c = 0;
        while c + 4 <= ks.len() {
            if p.prefetch && c + super::TOUCH_PREFETCH_AHEAD + 4 <= ks.len() {
                for l in 0..4 {
                    let k = *ks.get_unchecked(c + super::TOUCH_PREFETCH_AHEAD + l) as usize;
                    // SAFETY: k indexes the pair arrays and its grains the positions (caller);
                    // a prefetch reads nothing.
                    _mm_prefetch::<_MM_HINT_T0>(p.pos.as_ptr().add(*p.first.get_unchecked(k) as usize) as *const i8);
                    _mm_prefetch::<_MM_HINT_T0>(p.pos.as_ptr().add(*p.second.get_unchecked(k) as usize) as *const i8);
                    h.prefetch(k);
                }
            }
            let kv = _mm_loadu_si128(ks.as_ptr().add(c) as *const __m128i);
            let k = [0, 1, 2, 3].map(|l| *ks.get_unchecked(c + l) as usize);
            let r2 = separation2_of_four(k, p.first, p.second, p.image, p.images, p.pos);
            let touching = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(r2, _mm256_loadu_pd(reach2.as_ptr().add(c)))) as usize;
            _mm_storeu_si128(dst.add(count) as *mut __m128i, pack32(kv, touching));
            count += touching.count_ones() as usize;
            // The state test on the bits in general-purpose registers: the same test as a
            // vector `_mm256_cmpeq_epi64` of the bits against zero, which, built for AVX-512
            // (`-C target-cpu=native` on a Zen 5 host, or `znver4`; rustc 1.95), gave the
            // pooled path a −0.0 as stateless (`touching_test_matches_brute_force`).
            let dm = k.map(|k| (*h.delta_max.add(k)).to_bits());
            let stateless = (dm[0] == 0) as usize | ((dm[1] == 0) as usize) << 1 | ((dm[2] == 0) as usize) << 2 | ((dm[3] == 0) as usize) << 3;
            // One branch, taken only when a contact has just ended.
            let ended = !(stateless | touching) & 0xF;
            if ended != 0 {
                for (l, &k) in k.iter().enumerate() {
                    if (ended >> l) & 1 == 1 {
                        let (dm, xi) = h.pair(k);
                        *dm = 0.0;
                        *xi = [0.0; 3];
                    }
                }
            }
            c += 4;
        }
        (count, c)
    }
}

/// Evaluate pair `k` of `list`. Returns `None` (and clears the pair's state) when not touching.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn evaluate_pair<T: TangentialLaw>(
    k: usize,
    list: &VerletList,
    state: &ParticleState,
    normal_law: &WaltonBraun,
    law: &T,
    dt: f64,
    delta_max: &mut f64,
    xi: &mut [f64; 3],
) -> Option<PairForce> {
    pair_kernel::<T, false>(k, list, state, normal_law, law, dt, 0.0, delta_max, xi)
}

/// [`evaluate_pair`] in a Lees–Edwards box: the second grain is the image displaced by n a3
/// (n = `list.z_image(k)`), so the relative velocity gets v_x −= n `image_velocity`
/// (γ̇ L_z [m/s]). The separation already includes the shear through `list.shift()`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn evaluate_pair_sheared<T: TangentialLaw>(
    k: usize,
    list: &VerletList,
    state: &ParticleState,
    normal_law: &WaltonBraun,
    law: &T,
    dt: f64,
    image_velocity: f64,
    delta_max: &mut f64,
    xi: &mut [f64; 3],
) -> Option<PairForce> {
    pair_kernel::<T, true>(k, list, state, normal_law, law, dt, image_velocity, delta_max, xi)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn pair_kernel<T: TangentialLaw, const SHEARED: bool>(
    k: usize,
    list: &VerletList,
    state: &ParticleState,
    normal_law: &WaltonBraun,
    law: &T,
    dt: f64,
    image_velocity: f64,
    delta_max: &mut f64,
    xi: &mut [f64; 3],
) -> Option<PairForce> {
    let i = list.first()[k] as usize;
    let j = list.second()[k] as usize;
    let s = list.shift(k);
    let pi = state.position[i];
    let pj = state.position[j];
    let d = [pi[0] - pj[0] + s[0], pi[1] - pj[1] + s[1], pi[2] - pj[2] + s[2]];
    let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let (ri, rj) = (state.radius[i], state.radius[j]);
    let contact = ri + rj;
    if r2 >= contact * contact {
        // Most listed pairs are apart; write the state only when a contact has just ended.
        if *delta_max != 0.0 {
            *delta_max = 0.0;
            *xi = [0.0; 3];
        }
        return None;
    }
    let r = r2.sqrt();
    let inv_r = 1.0 / r;
    let n = [d[0] * inv_r, d[1] * inv_r, d[2] * inv_r];
    let delta = contact - r;
    let f_n = normal_law.force(delta, delta_max);
    let li = ri - 0.5 * delta;
    let lj = rj - 0.5 * delta;
    let (wi, wj) = (state.omega[i], state.omega[j]);
    let w = [li * wi[0] + lj * wj[0], li * wi[1] + lj * wj[1], li * wi[2] + lj * wj[2]];
    let wxn = cross(w, n);
    let (vi, vj) = (state.velocity[i], state.velocity[j]);
    let mut vc = [vi[0] - vj[0] - wxn[0], vi[1] - vj[1] - wxn[1], vi[2] - vj[2] - wxn[2]];
    if SHEARED {
        vc[0] -= list.z_image(k) as f64 * image_velocity;
    }
    let vn = vc[0] * n[0] + vc[1] * n[1] + vc[2] * n[2];
    let vt = [vc[0] - vn * n[0], vc[1] - vn * n[1], vc[2] - vn * n[2]];
    let wall_pair = state.kind[i].is_wall() || state.kind[j].is_wall();
    let ft = law.force(vt, f_n, n, xi, wall_pair, dt);
    let nxf = cross(n, ft);
    Some(PairForce {
        force: [f_n * n[0] + ft[0], f_n * n[1] + ft[1], f_n * n[2] + ft[2]],
        n_cross_ft: nxf,
        lever: [li, lj],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::Domain;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The touching test (four pairs at a time on AVX2 hosts, the tail one by one) against a
    /// brute-force test of every listed pair: the same pairs in the same order, and the state
    /// reset on exactly the pairs that had state (any bits but +0.0, so −0.0 too) and no longer
    /// touch. The dense random beds of the lanes' test (a fifth to four fifths of the near
    /// pairs touch), slab with walls and Lees–Edwards, near lists of every length modulo 4,
    /// serial and on a pool.
    #[test]
    fn touching_test_matches_brute_force() {
        use super::lanes::tests::bed;
        let l = [8e-3, 7e-3, 6e-3];
        let slab = Domain::slab(l[0], l[1], [0.0, l[2]]).unwrap();
        let le = Domain::lees_edwards(l[0], l[1], l[2], 3.0, 0.37 * l[0]).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let mut lengths_mod_4 = [false; 4];
        for (seed, domain) in (0..8u64).zip([&slab, &le].into_iter().cycle()) {
            let (mut s, mut list, mut h) = bed(seed, domain, l, domain.lees_edwards.is_none());
            // The grains shrunk, so that about half the near pairs touch, and listed again.
            for r in s.radius.iter_mut() {
                *r *= 0.8;
            }
            list.build(&s.position, &s.radius, &s.kind, domain).unwrap();
            h.carry_over(&list, &s.id);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            for k in 0..list.len() {
                h.delta_max[k] = match k % 4 {
                    0 => 0.0,
                    1 => -0.0,
                    _ => 1e-6 * rng.gen::<f64>(),
                };
                h.xi[k] = [1e-7, -2e-7, 3e-7];
            }
            list.build_near(&s.position, &s.radius, &h.delta_max);
            lengths_mod_4[list.near().len() % 4] = true;
            // Brute force over every listed pair.
            let touches = |k: usize| {
                let (i, j) = (list.first()[k] as usize, list.second()[k] as usize);
                let sh = list.shift(k);
                let d = [0, 1, 2].map(|a| s.position[i][a] - s.position[j][a] + sh[a]);
                let reach = s.radius[i] + s.radius[j];
                d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < reach * reach
            };
            let want: Vec<u32> = (0..list.len()).filter(|&k| touches(k)).map(|k| k as u32).collect();
            let mut want_h = h.clone();
            for &k in list.near() {
                let k = k as usize;
                if !touches(k) && want_h.delta_max[k].to_bits() != 0 {
                    want_h.delta_max[k] = 0.0;
                    want_h.xi[k] = [0.0; 3];
                }
            }
            let near = list.near().len();
            assert!(want.len() * 5 > near && want.len() * 5 < near * 4, "{} of {near} near pairs touch", want.len());
            let ended = (0..list.len()).filter(|&k| h.delta_max[k].to_bits() != want_h.delta_max[k].to_bits()).count();
            assert!(ended > 50, "only {ended} contacts end");
            for p in [None, Some(&pool)] {
                let (mut got_h, mut got, mut runs) = (h.clone(), Vec::new(), Vec::new());
                find_touching(&list, &s, &mut got_h, &mut got, p, &mut runs);
                let differ = |a: &[u32], b: &[u32]| a.iter().zip(b).position(|(x, y)| x != y);
                assert!(got == want, "seed {seed}: {} touching pairs, {} expected, first difference at {:?}", got.len(), want.len(), differ(&got, &want));
                let wrong = (0..list.len()).find(|&k| got_h.delta_max[k].to_bits() != want_h.delta_max[k].to_bits() || got_h.xi[k] != want_h.xi[k]);
                assert!(wrong.is_none(), "seed {seed}: pair {wrong:?} has the wrong state");
            }
        }
        assert_eq!(lengths_mod_4, [true; 4], "near-list lengths modulo 4 not all covered");
    }

    /// The contact state follows its pair of ids across a rebuild after the particles were
    /// reordered and moved: each pair of the new list gets what the same two ids held
    /// before (a brute-force map) or zeros, with dense ids (the per-id table) and sparse ones
    /// (the bisection), serial and on a pool; and a restored contact naming an absent id
    /// changes nothing else.
    #[test]
    fn history_follows_the_ids_across_a_reordered_rebuild() {
        use super::lanes::tests::bed;
        use std::collections::HashMap;
        let l = [8e-3, 7e-3, 6e-3];
        let domain = Domain::slab(l[0], l[1], [0.0, l[2]]).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        for (seed, sparse) in [(0u64, false), (1, true), (2, false), (3, true)] {
            let (mut s, mut list, mut h) = bed(seed, &domain, l, true);
            if sparse {
                for id in s.id.iter_mut() {
                    *id = *id * 1000 + 7;
                }
            }
            let before: HashMap<u64, (f64, [f64; 3])> = (0..list.len()).filter(|&k| h.delta_max[k] > 0.0).map(|k| (pair_key(s.id[list.first()[k] as usize], s.id[list.second()[k] as usize]), (h.delta_max[k], h.xi[k]))).collect();
            assert!(before.len() > 200, "only {} contacts", before.len());
            h.stash(&list, &s.id);
            assert_eq!(h.by_low_id.is_empty(), sparse, "the table is for dense ids only");
            // A new order and a small move, so that pairs come and go.
            let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
            let mut order: Vec<u32> = (0..s.len() as u32).collect();
            for a in (1..order.len()).rev() {
                order.swap(a, rng.gen_range(0..=a));
            }
            s.permute(&order);
            for x in s.position.iter_mut() {
                for (a, c) in x.iter_mut().enumerate() {
                    *c = (*c + 2e-5 * (rng.gen::<f64>() - 0.5)).clamp(1e-9, l[a] - 1e-9);
                }
            }
            list.build(&s.position, &s.radius, &s.kind, &domain).unwrap();
            let want = |k: usize| before.get(&pair_key(s.id[list.first()[k] as usize], s.id[list.second()[k] as usize])).copied().unwrap_or((0.0, [0.0; 3]));
            let kept = (0..list.len()).filter(|&k| want(k).0 > 0.0).count();
            assert!(kept > 100, "{kept} of {} contacts still listed", before.len());
            for p in [None, Some(&pool)] {
                let mut got = h.clone();
                got.carry_over_on(&list, &s.id, p);
                let wrong = (0..list.len()).find(|&k| (got.delta_max[k].to_bits(), got.xi[k].map(f64::to_bits)) != (want(k).0.to_bits(), want(k).1.map(f64::to_bits)));
                assert!(wrong.is_none(), "seed {seed}, sparse {sparse}: pair {wrong:?} has the wrong state");
            }
            // From a checkpoint with one contact of an id not in the bed.
            h.carry_over(&list, &s.id);
            let mut contacts = h.active(&list, &s.id);
            let (dm, xi) = (h.delta_max.clone(), h.xi.clone());
            contacts.push((u32::MAX - 1, u32::MAX, 1e-6, [0.0; 3]));
            h.restore(&list, &s.id, &contacts);
            assert!(h.delta_max == dm && h.xi == xi, "seed {seed}: a restore changed the state");
        }
    }
}
