//! The threaded scatter of the pair forces: each task owns a range of grains.
//!
//! The serial pair loop adds each touching pair's force F_k to its first grain and −F_k to
//! its second, in increasing pair index k, so grain i ends with
//!
//! ```text
//! F_i = (((0 + s_1 F_k1) + s_2 F_k2) + …),  k1 < k2 < …,  s = +1 (first) or −1 (second),
//! ```
//!
//! and the same for the torques (τ_first or τ_second of each pair). A task that walks the
//! whole list of results in pair order and applies only the terms of its own grains forms the
//! same floating-point sums term by term, so the forces do not depend on the number of threads
//! or on how the grains are split — and the grains can be split, since no two tasks write the
//! same grain. Each task reads every result (a stream) and writes its share.

use super::PairForce;
use crate::neighbor::VerletList;
use crate::state::ParticleState;

/// Adds the results `results` of the pairs `touching` (increasing pair indices of `list`;
/// [`PairForce::APART`] for a pair the kernel found apart) to the forces and torques of `state`, split into
/// one range of grains per thread of `pool`: the same bits as the serial scatter in pair order
/// (module docs), whatever the number of threads.
pub fn scatter_by_owner(list: &VerletList, touching: &[u32], results: &[PairForce], state: &mut ParticleState, pool: &rayon::ThreadPool) {
    use rayon::prelude::*;
    assert_eq!(touching.len(), results.len(), "one result per touching pair");
    let n = state.len();
    assert!(list.max_index() <= n, "neighbor list does not match the particle arrays");
    let (first, second) = (list.first(), list.second());
    let per = n.div_ceil(pool.current_num_threads().max(1)).max(1);
    let (force, torque) = (&mut state.force[..n], &mut state.torque[..n]);
    pool.install(|| {
        force.par_chunks_mut(per).zip(torque.par_chunks_mut(per)).enumerate().for_each(|(c, (f, t))| {
            let lo = c * per;
            let len = f.len();
            for (&k, r) in touching.iter().zip(results) {
                let (i, j) = (first[k as usize] as usize, second[k as usize] as usize);
                // Wrapping offsets: one compare per grain for lo ≤ i < lo + len.
                let (oi, oj) = (i.wrapping_sub(lo), j.wrapping_sub(lo));
                // The grains first, the result only for a pair of this task's: with the
                // particles sorted in space most pairs of the other tasks are skipped without
                // reading their 64-byte results.
                if oi >= len && oj >= len {
                    continue;
                }
                if r.is_apart() {
                    continue;
                }
                if oi < len {
                    let tau = r.torque_first();
                    for a in 0..3 {
                        f[oi][a] += r.force[a];
                        t[oi][a] += tau[a];
                    }
                }
                if oj < len {
                    let tau = r.torque_second();
                    for a in 0..3 {
                        f[oj][a] -= r.force[a];
                        t[oj][a] += tau[a];
                    }
                }
            }
        });
    });
}
