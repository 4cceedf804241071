//! The pair loop's kernel in lanes: up to [`LANES`] listed pairs at a time, stage by stage.
//!
//! The equations are those of [`super::evaluate_pair`] (see the [`super`] module docs):
//!
//! ```text
//! n̂ = r_ij/|r_ij|,  δ = R_i + R_j − |r_ij|,  l = R − δ/2
//! v_c = v_i − v_j − (l_i ω_i + l_j ω_j) × n̂,  v_t = v_c − (v_c·n̂) n̂
//! F_i = F_n(δ) n̂ + F_t(v_t, F_n),  n̂ × F_t and [l_i, l_j] for the torques
//! ```
//!
//! with every pair's arithmetic the same operations in the same order, so the same bits
//! (asserted against the one-pair kernel in the tests below).
//!
//! Why lanes: one pair's force is a dependent chain of two square roots and two divisions
//! (the unit normal, then the friction's |v_t|) plus the loads before them, some 130 cycles
//! of latency, more than the out-of-order window covers at ~150 instructions a pair. Staged
//! over [`LANES`] independent pairs, the chains overlap and the stages without per-pair state
//! vectorize. Apart pairs (none in practice: the loop gets the pairs [`super::find_touching`]
//! found touching) get [`PairForce::APART`] and their state cleared, as in the one-pair form.

use super::{PairForce, SharedHistory, TangentialLaw, WaltonBraun};
use crate::neighbor::VerletList;
use crate::state::ParticleState;

/// Pairs per call of `evaluate_lanes`.
pub const LANES: usize = 8;

/// One f64 per lane.
pub type Lanes = [f64; LANES];

/// Contact forces of the listed pairs `ks` (at most [`LANES`]) into `out` (one slot each),
/// updating their δ_max [m] and ξ [m]. `SHEARED` selects the Lees–Edwards form, with image
/// velocity `image_velocity` = γ̇ L_z [m/s]; `dt` [s] is the time step.
///
/// # Safety
/// Every k in `ks` is below the length of `history`'s views, the ks are distinct, and no other
/// reference to their pair states is live during the call.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn evaluate_lanes<T: TangentialLaw, const SHEARED: bool>(
    ks: &[u32],
    list: &VerletList,
    state: &ParticleState,
    normal_law: &WaltonBraun,
    law: &T,
    dt: f64,
    image_velocity: f64,
    history: SharedHistory,
    out: &mut [PairForce],
) {
    let m = ks.len();
    assert!(m <= LANES && out.len() == m, "{m} pairs for {} result slots (at most {LANES})", out.len());
    // Gather. Lanes past m stay zero: their arithmetic below gives NaN or inf, never read.
    let mut d: [Lanes; 3] = [[0.0; LANES]; 3];
    let mut dv: [Lanes; 3] = [[0.0; LANES]; 3];
    let mut wi: [Lanes; 3] = [[0.0; LANES]; 3];
    let mut wj: [Lanes; 3] = [[0.0; LANES]; 3];
    let (mut ri, mut rj): (Lanes, Lanes) = ([0.0; LANES], [0.0; LANES]);
    let mut wall = [false; LANES];
    let mut z_shift: Lanes = [0.0; LANES];
    for l in 0..m {
        let k = ks[l] as usize;
        let i = list.first()[k] as usize;
        let j = list.second()[k] as usize;
        let s = list.shift(k);
        let (pi, pj) = (state.position[i], state.position[j]);
        let (vi, vj) = (state.velocity[i], state.velocity[j]);
        let (oi, oj) = (state.omega[i], state.omega[j]);
        for a in 0..3 {
            d[a][l] = pi[a] - pj[a] + s[a];
            dv[a][l] = vi[a] - vj[a];
            wi[a][l] = oi[a];
            wj[a][l] = oj[a];
        }
        ri[l] = state.radius[i];
        rj[l] = state.radius[j];
        wall[l] = state.kind[i].is_wall() || state.kind[j].is_wall();
        if SHEARED {
            z_shift[l] = list.z_image(k) as f64 * image_velocity;
        }
    }
    // Geometry: separation, unit normal, overlap.
    let mut apart = [false; LANES];
    let mut n: [Lanes; 3] = [[0.0; LANES]; 3];
    let mut delta: Lanes = [0.0; LANES];
    for l in 0..LANES {
        let r2 = d[0][l] * d[0][l] + d[1][l] * d[1][l] + d[2][l] * d[2][l];
        let contact = ri[l] + rj[l];
        apart[l] = r2 >= contact * contact;
        let r = r2.sqrt();
        let inv_r = 1.0 / r;
        for a in 0..3 {
            n[a][l] = d[a][l] * inv_r;
        }
        delta[l] = contact - r;
    }
    // Normal law, with the per-pair state.
    let mut f_n: Lanes = [0.0; LANES];
    let mut active = [false; LANES];
    let mut xi: [[f64; 3]; LANES] = [[0.0; 3]; LANES];
    let mut xi_of: [*mut [f64; 3]; LANES] = [std::ptr::null_mut(); LANES];
    for l in 0..m {
        let (dm, x) = history.pair(ks[l] as usize);
        if apart[l] {
            if *dm != 0.0 {
                *dm = 0.0;
                *x = [0.0; 3];
            }
            continue;
        }
        f_n[l] = normal_law.force(delta[l], dm);
        active[l] = true;
        if T::SPRING {
            xi[l] = *x;
            xi_of[l] = x;
        }
    }
    // Contact-point velocity and its tangential part.
    let (mut li, mut lj): (Lanes, Lanes) = ([0.0; LANES], [0.0; LANES]);
    let mut vt: [Lanes; 3] = [[0.0; LANES]; 3];
    for l in 0..LANES {
        li[l] = ri[l] - 0.5 * delta[l];
        lj[l] = rj[l] - 0.5 * delta[l];
        let w = [li[l] * wi[0][l] + lj[l] * wj[0][l], li[l] * wi[1][l] + lj[l] * wj[1][l], li[l] * wi[2][l] + lj[l] * wj[2][l]];
        let nl = [n[0][l], n[1][l], n[2][l]];
        let wxn = super::cross(w, nl);
        let mut vc = [dv[0][l] - wxn[0], dv[1][l] - wxn[1], dv[2][l] - wxn[2]];
        if SHEARED {
            vc[0] -= z_shift[l];
        }
        let vn = vc[0] * nl[0] + vc[1] * nl[1] + vc[2] * nl[2];
        for a in 0..3 {
            vt[a][l] = vc[a] - vn * nl[a];
        }
    }
    // Tangential law and the results.
    let ft = law.force_lanes(&vt, &f_n, &n, &mut xi, &wall, &active, dt);
    for l in 0..m {
        if !active[l] {
            out[l] = PairForce::APART;
            continue;
        }
        if T::SPRING {
            *xi_of[l] = xi[l];
        }
        let nl = [n[0][l], n[1][l], n[2][l]];
        let ftl = [ft[0][l], ft[1][l], ft[2][l]];
        out[l] = PairForce {
            force: [f_n[l] * nl[0] + ftl[0], f_n[l] * nl[1] + ftl[1], f_n[l] * nl[2] + ftl[2]],
            n_cross_ft: super::cross(nl, ftl),
            lever: [li[l], lj[l]],
        };
    }
}

/// Fewest particles (free and wall) for which the pair loop uses `prefetch_grains`. Reference
/// bed, one thread (`examples/shear_bed`, `chargedem bench --model mechanics`): at N = 1000,
/// where the grains fit in L2, the hints cost 12 % of the contact stage (0.57 → 0.64 s per
/// 20 000 steps); at N = 10⁵ they save 8–25 % of it (1.23–1.51 → 1.10–1.12 s per 300 steps).
pub const PREFETCH_MIN_PARTICLES: usize = 10_000;

/// The pairs of chunk `c + 1` of `pairs` cut in chunks of [`LANES`] (empty past the end): what
/// to prefetch while chunk `c` is evaluated.
#[inline(always)]
pub(crate) fn lanes_after(pairs: &[u32], c: usize) -> &[u32] {
    let lo = ((c + 1) * LANES).min(pairs.len());
    &pairs[lo..(lo + LANES).min(pairs.len())]
}

/// Asks the cache for the grain data that [`evaluate_lanes`] and the scatter will read for the
/// pairs `ks` (positions, velocities, spins, forces, torques, radii) and for their δ_max: at
/// N = 10⁵ the grains outgrow L2, and without it the lanes wait on those loads in turn (the
/// radii and δ_max unprefetched held 8.1 and 5.2 % of the pair loop's samples there; the
/// wall test reads the one-byte `kind` rather than 1/m for the same reason; figures in
/// docs/performance.md). A hint only (no effect on any value); a no-op off x86-64.
#[inline(always)]
pub(crate) fn prefetch_grains(ks: &[u32], list: &VerletList, state: &ParticleState, history: SharedHistory) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let n = state.len();
        for &k in ks {
            let k = k as usize;
            if k >= list.len() {
                continue;
            }
            history.prefetch(k);
            for g in [list.first()[k] as usize, list.second()[k] as usize] {
                if g < n {
                    // SAFETY: prefetching reads nothing; the addresses are in bounds anyway.
                    unsafe {
                        _mm_prefetch::<_MM_HINT_T0>(state.position.as_ptr().add(g) as *const i8);
                        _mm_prefetch::<_MM_HINT_T0>(state.velocity.as_ptr().add(g) as *const i8);
                        _mm_prefetch::<_MM_HINT_T0>(state.omega.as_ptr().add(g) as *const i8);
                        _mm_prefetch::<_MM_HINT_T0>(state.force.as_ptr().add(g) as *const i8);
                        _mm_prefetch::<_MM_HINT_T0>(state.torque.as_ptr().add(g) as *const i8);
                        _mm_prefetch::<_MM_HINT_T0>(state.radius.as_ptr().add(g) as *const i8);
                    }
                }
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (ks, list, state, history);
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::contact::{evaluate_pair, evaluate_pair_sheared, ContactHistory, CundallStrack, HaffWerner};
    use crate::domain::Domain;
    use crate::state::Kind;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const R: f64 = 5e-4;

    /// A dense random bed (many overlaps, some pairs apart) with random motion; a quarter of
    /// the grains at rest, so that some pairs have v_t = 0 exactly.
    pub(in crate::contact) fn bed(seed: u64, domain: &Domain, l: [f64; 3], walls: bool) -> (ParticleState, VerletList, ContactHistory) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut s = ParticleState::default();
        for id in 0..500u32 {
            let at_rest = id % 4 == 0;
            let wall = walls && id % 10 == 1;
            let kind = match (wall, id % 20 == 1) {
                (false, _) => Kind::Free,
                (true, true) => Kind::WallBottom,
                (true, false) => Kind::WallTop,
            };
            let x = [rng.gen::<f64>() * l[0], rng.gen::<f64>() * l[1], rng.gen::<f64>() * l[2]];
            let v = if at_rest { [0.0; 3] } else { [rng.gen::<f64>() - 0.5, rng.gen::<f64>() - 0.5, rng.gen::<f64>() - 0.5].map(|c| 0.1 * c) };
            s.push(id, kind, x, v, R * (0.9 + 0.2 * rng.gen::<f64>()), 1e-6, 0.4);
            if !at_rest && !wall {
                s.omega[id as usize] = [rng.gen::<f64>() - 0.5, rng.gen::<f64>() - 0.5, rng.gen::<f64>() - 0.5].map(|c| 400.0 * c);
            }
        }
        let mut list = VerletList::new(0.3 * R);
        list.build(&s.position, &s.radius, &s.kind, domain).unwrap();
        let mut h = ContactHistory::default();
        h.carry_over(&list, &s.id);
        // Loading, unloading and fresh contacts, and state on some pairs now apart.
        for k in 0..list.len() {
            h.delta_max[k] = match k % 3 {
                0 => 0.0,
                1 => 1e-6 * rng.gen::<f64>(),
                _ => 0.2 * R * rng.gen::<f64>(),
            };
            h.xi[k] = [rng.gen::<f64>() - 0.5, rng.gen::<f64>() - 0.5, rng.gen::<f64>() - 0.5].map(|c| 1e-6 * c);
        }
        (s, list, h)
    }

    fn same(a: &PairForce, b: &PairForce) -> bool {
        let bits = |p: &PairForce| (p.force.map(f64::to_bits), p.n_cross_ft.map(f64::to_bits), p.lever.map(f64::to_bits));
        (a.is_apart() && b.is_apart()) || bits(a) == bits(b)
    }

    /// Every listed pair (touching or not), in chunks of every length up to LANES, against the
    /// one-pair kernel: the same bits in the results and in δ_max and ξ.
    fn lanes_match_one_pair<T: TangentialLaw, const SHEARED: bool>(law: T, domain: &Domain, l: [f64; 3], walls: bool, u: f64) {
        let normal = WaltonBraun::new(800.0, 3200.0).unwrap();
        let dt = 5e-5;
        for seed in 0..3 {
            let (s, list, h0) = bed(seed, domain, l, walls);
            let (mut h_one, mut h_lanes) = (h0.clone(), h0.clone());
            let want: Vec<PairForce> = (0..list.len())
                .map(|k| {
                    let p = if SHEARED {
                        evaluate_pair_sheared(k, &list, &s, &normal, &law, dt, u, &mut h_one.delta_max[k], &mut h_one.xi[k])
                    } else {
                        evaluate_pair(k, &list, &s, &normal, &law, dt, &mut h_one.delta_max[k], &mut h_one.xi[k])
                    };
                    p.unwrap_or(PairForce::APART)
                })
                .collect();
            let touching = want.iter().filter(|p| !p.is_apart()).count();
            assert!(touching > 100 && touching + 100 < list.len(), "{touching} of {} pairs touch", list.len());
            let ks: Vec<u32> = (0..list.len() as u32).collect();
            let mut got = vec![PairForce::default(); list.len()];
            let hist = SharedHistory::new(&mut h_lanes, list.len());
            let (mut at, mut width) = (0, 1);
            while at < ks.len() {
                let end = (at + width).min(ks.len());
                // SAFETY: distinct ks below list.len(); h_lanes is used only through hist here.
                unsafe { evaluate_lanes::<T, SHEARED>(&ks[at..end], &list, &s, &normal, &law, dt, u, hist, &mut got[at..end]) };
                at = end;
                width = width % LANES + 1;
            }
            for k in 0..list.len() {
                assert!(same(&got[k], &want[k]), "pair {k}: {:?} against {:?}", got[k], want[k]);
            }
            assert_eq!(h_lanes.delta_max.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), h_one.delta_max.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
            assert_eq!(h_lanes.xi.iter().map(|v| v.map(f64::to_bits)).collect::<Vec<_>>(), h_one.xi.iter().map(|v| v.map(f64::to_bits)).collect::<Vec<_>>());
            let still = want.iter().filter(|p| !p.is_apart() && p.n_cross_ft == [0.0; 3]).count();
            assert!(still > 0, "no pair with v_t = 0 in seed {seed}");
        }
    }

    #[test]
    fn lanes_give_the_bits_of_the_one_pair_kernel() {
        let l = [8e-3, 7e-3, 6e-3];
        let slab = Domain::slab(l[0], l[1], [0.0, l[2]]).unwrap();
        let hw = HaffWerner { mu: 0.4, gamma_grain: 7.2e-4, gamma_wall: 1.44e-3 };
        let cs = CundallStrack { mu: 0.4, k_tangential: 600.0 };
        lanes_match_one_pair::<_, false>(hw, &slab, l, true, 0.0);
        lanes_match_one_pair::<_, false>(cs, &slab, l, true, 0.0);
        let le = Domain::lees_edwards(l[0], l[1], l[2], 3.0, 0.37 * l[0]).unwrap();
        lanes_match_one_pair::<_, true>(hw, &le, l, false, 3.0 * l[2]);
        lanes_match_one_pair::<_, true>(cs, &le, l, false, 3.0 * l[2]);
    }
}
