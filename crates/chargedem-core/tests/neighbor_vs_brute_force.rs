//! The Verlet list finds exactly the pairs that a brute-force search finds.

mod common;
use common::*;

use chargedem_core::builder::draw_radii;
use chargedem_core::domain::Domain;
use chargedem_core::neighbor::verlet_list::brute_force_pairs;
use chargedem_core::neighbor::VerletList;
use chargedem_core::state::Kind;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_config(seed: u64, n: usize, lx: f64, ly: f64, z: (f64, f64), walls: usize) -> (Vec<[f64; 3]>, Vec<f64>, Vec<Kind>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut radius = draw_radii(&mut rng, n, RBAR, 0.05);
    let mut pos: Vec<[f64; 3]> = (0..n).map(|_| [rng.gen::<f64>() * lx, rng.gen::<f64>() * ly, z.0 + rng.gen::<f64>() * (z.1 - z.0)]).collect();
    let mut kind = vec![Kind::Free; n];
    // Put some grains right at the periodic faces and corners.
    for k in 0..n.min(8) {
        pos[k][0] = if k % 2 == 0 { 1e-9 } else { lx - 1e-9 };
        pos[k][1] = if (k / 2) % 2 == 0 { 1e-9 } else { ly - 1e-9 };
    }
    for w in 0..walls {
        pos.push([rng.gen::<f64>() * lx, rng.gen::<f64>() * ly, if w % 2 == 0 { z.0 } else { z.1 }]);
        radius.push(RBAR);
        kind.push(if w % 2 == 0 { Kind::WallBottom } else { Kind::WallTop });
    }
    (pos, radius, kind)
}

fn sorted_pairs(list: &VerletList) -> Vec<(u32, u32)> {
    let mut v: Vec<(u32, u32)> = list.first().iter().zip(list.second()).map(|(a, b)| (*a, *b)).collect();
    v.sort_unstable();
    v
}

#[test]
fn verlet_list_equals_brute_force_slab_and_periodic() {
    for seed in 0..4u64 {
        for &skin in &[0.05 * RBAR, 0.2 * RBAR, 0.6 * RBAR] {
            for &(lx, ly) in &[(20.0 * RBAR, 20.0 * RBAR), (13.0 * RBAR, 9.0 * RBAR), (7.0 * RBAR, 25.0 * RBAR)] {
                // Walled slab.
                let (pos, radius, kind) = random_config(seed, 400, lx, ly, (0.0, 15.0 * RBAR), 40);
                let domain = Domain::slab(lx, ly, [0.0, 15.0 * RBAR]).unwrap();
                let mut list = VerletList::new(skin);
                list.build(&pos, &radius, &kind, &domain).unwrap();
                let brute = brute_force_pairs(&pos, &radius, &kind, &domain, skin);
                assert!(!brute.is_empty());
                assert_eq!(sorted_pairs(&list), brute, "slab seed={seed} skin={skin} box=({lx},{ly})");
                // Fully periodic.
                let lz = 11.0 * RBAR;
                let (pos, radius, kind) = random_config(seed + 100, 300, lx, ly, (0.0, lz - 1e-12), 0);
                let domain = Domain::periodic(lx, ly, lz).unwrap();
                let mut list = VerletList::new(skin);
                list.build(&pos, &radius, &kind, &domain).unwrap();
                let brute = brute_force_pairs(&pos, &radius, &kind, &domain, skin);
                assert_eq!(sorted_pairs(&list), brute, "periodic seed={seed} skin={skin} box=({lx},{ly},{lz})");
            }
        }
    }
}

#[test]
fn stored_shift_is_the_minimum_image() {
    let (lx, ly) = (12.0 * RBAR, 12.0 * RBAR);
    let (pos, radius, kind) = random_config(7, 300, lx, ly, (0.0, 12.0 * RBAR), 0);
    let domain = Domain::slab(lx, ly, [0.0, 12.0 * RBAR]).unwrap();
    let mut list = VerletList::new(0.3 * RBAR);
    list.build(&pos, &radius, &kind, &domain).unwrap();
    for k in 0..list.len() {
        let (i, j) = (list.first()[k] as usize, list.second()[k] as usize);
        let d = [pos[i][0] - pos[j][0], pos[i][1] - pos[j][1], pos[i][2] - pos[j][2]];
        let s = domain.minimum_image_shift(d);
        assert_eq!(s, list.shift(k));
    }
}

#[test]
fn cutoff_above_half_box_is_refused() {
    let domain = Domain::slab(3.0 * RBAR, 20.0 * RBAR, [0.0, 10.0 * RBAR]).unwrap();
    let mut list = VerletList::new(0.2 * RBAR);
    let err = list.build(&[[0.0, 0.0, 1e-3]], &[RBAR], &[Kind::Free], &domain).unwrap_err();
    assert!(err.to_string().contains("half the period"), "{err}");
}

/// The threaded build and near selection give the same list, in the same order, as the
/// serial ones (runs of `BUILD_CHUNK` particles and pairs joined in order).
#[test]
fn threaded_build_equals_serial_build() {
    use chargedem_core::neighbor::verlet_list::BUILD_CHUNK;
    let (l, h) = (40.0 * RBAR, 30.0 * RBAR);
    let (pos, radius, kind) = random_config(3, 3 * BUILD_CHUNK + 517, l, l, (0.0, h), 200);
    let domain = Domain::slab(l, l, [0.0, h]).unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let mut serial = VerletList::new(0.2 * RBAR);
    let mut threaded = VerletList::new(0.2 * RBAR);
    serial.build(&pos, &radius, &kind, &domain).unwrap();
    threaded.build_on(&pos, &radius, &kind, &domain, Some(&pool)).unwrap();
    assert!(serial.len() > 2 * BUILD_CHUNK, "{} pairs: too few to split the near selection", serial.len());
    assert_eq!(serial.first(), threaded.first());
    assert_eq!(serial.second(), threaded.second());
    assert_eq!(serial.image(), threaded.image());
    // Some pairs with contact state, so that the selection keeps a few far pairs too.
    let delta_max: Vec<f64> = (0..serial.len()).map(|k| if k % 97 == 0 { 1e-7 } else { 0.0 }).collect();
    serial.build_near(&pos, &radius, &delta_max);
    threaded.build_near_on(&pos, &radius, &delta_max, Some(&pool));
    assert!(!serial.near().is_empty());
    assert_eq!(serial.near(), threaded.near());
    assert_eq!(serial.near_reach2(), threaded.near_reach2());
}

/// The near selection (four pairs at a time on AVX2 hosts, the rest one by one) against a
/// brute-force test of every listed pair: kept when |x_i − x_j + s| < R_i + R_j + s_near or
/// δ_max != 0 (so +0.0 and −0.0 mean no state, a NaN means state), with (R_i + R_j)² stored,
/// bit for bit; slab with walls and Lees–Edwards, lists of every length modulo 4, serial and
/// on a pool.
#[test]
fn near_selection_equals_brute_force() {
    use chargedem_core::neighbor::verlet_list::NEAR_FRACTION;
    let (l, h) = (12.0 * RBAR, 10.0 * RBAR);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let mut lengths_mod_4 = [false; 4];
    for seed in 0..16u64 {
        let sheared = seed % 2 == 1;
        let (pos, radius, kind) = random_config(seed, 300 + seed as usize, l, l, (0.0, h), if sheared { 0 } else { 40 });
        let domain = if sheared { Domain::lees_edwards(l, l, h, 2.0, 0.3 * l).unwrap() } else { Domain::slab(l, l, [0.0, h]).unwrap() };
        let mut list = VerletList::new(0.2 * RBAR);
        list.build(&pos, &radius, &kind, &domain).unwrap();
        let states = [0.0, -0.0, 1e-7, f64::NAN, 0.0, 0.0, 0.0];
        let delta_max: Vec<f64> = (0..list.len()).map(|k| states[k % states.len()]).collect();
        let s_near = NEAR_FRACTION * list.skin;
        let mut want = Vec::new();
        let mut want_reach2 = Vec::new();
        for k in 0..list.len() {
            let (i, j) = (list.first()[k] as usize, list.second()[k] as usize);
            let sh = list.shift(k);
            let d = [0, 1, 2].map(|a| pos[i][a] - pos[j][a] + sh[a]);
            let reach = radius[i] + radius[j] + s_near;
            if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < reach * reach || delta_max[k] != 0.0 {
                want.push(k as u32);
                want_reach2.push(((radius[i] + radius[j]) * (radius[i] + radius[j])).to_bits());
            }
        }
        let far_kept = want.iter().filter(|&&k| delta_max[k as usize] != 0.0).count();
        assert!(want.len() > 100 && far_kept > 20 && want.len() < list.len(), "{} of {} pairs kept", want.len(), list.len());
        lengths_mod_4[list.len() % 4] = true;
        for p in [None, Some(&pool)] {
            list.build_near_on(&pos, &radius, &delta_max, p);
            assert_eq!(list.near(), &want[..], "seed {seed}");
            assert_eq!(list.near_reach2().iter().map(|v| v.to_bits()).collect::<Vec<_>>(), want_reach2, "seed {seed}");
        }
    }
    assert_eq!(lengths_mod_4, [true; 4], "list lengths modulo 4 not all covered");
}

/// `near_bounds_list`: on every step of random walks (a few grains drifting steadily, so that
/// lists age to a rebuild) at which the near list is fresh and the bound is claimed, the
/// list does not need a rebuild, so that deferring its test to the steps with a stale near
/// list (as `System` does) changes no decision; and the bound holds on most steps but not
/// all (it fails as a list ages).
#[test]
fn a_fresh_near_list_bounds_the_list_displacements() {
    let (l, h) = (14.0 * RBAR, 12.0 * RBAR);
    let (mut pos, radius, kind) = random_config(5, 500, l, l, (0.0, h), 0);
    let domain = Domain::slab(l, l, [-RBAR, h + RBAR]).unwrap();
    let skin = 0.2 * RBAR;
    let mut list = VerletList::new(skin);
    list.build(&pos, &radius, &kind, &domain).unwrap();
    let delta_max = |list: &VerletList| vec![0.0; list.len()];
    list.build_near(&pos, &radius, &delta_max(&list));
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (mut claimed, mut unclaimed, mut rebuilds) = (0, 0, 0);
    for _ in 0..4000 {
        for (k, p) in pos.iter_mut().enumerate() {
            for c in p.iter_mut() {
                *c += 0.004 * skin * (2.0 * rng.gen::<f64>() - 1.0);
            }
            if k % 50 == 0 {
                p[0] += 0.003 * skin;
            }
        }
        let near_stale = pos.iter().zip(list.near_reference()).any(|(p, r)| {
            let d = [p[0] - r[0], p[1] - r[1], p[2] - r[2]];
            d[0] * d[0] + d[1] * d[1] + d[2] * d[2] > list.near_limit2()
        });
        if !near_stale {
            if list.near_bounds_list() {
                claimed += 1;
                assert!(!list.needs_rebuild(&pos), "a fresh near list and the bound, yet the list is stale");
            } else {
                unclaimed += 1;
            }
            continue;
        }
        if list.needs_rebuild(&pos) {
            for p in pos.iter_mut() {
                p[0] = p[0].rem_euclid(l);
                p[1] = p[1].rem_euclid(l);
            }
            list.build(&pos, &radius, &kind, &domain).unwrap();
            assert!(!list.near_bounds_list(), "a build alone does not bound the list");
            rebuilds += 1;
        }
        list.build_near(&pos, &radius, &delta_max(&list));
    }
    assert!(rebuilds >= 3, "{rebuilds} rebuilds: the lists did not age");
    assert!(claimed > 5 * unclaimed && unclaimed > 0, "bound claimed on {claimed} steps, not on {unclaimed}");
}
