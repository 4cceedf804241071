//! Lees–Edwards boundaries (physics.md §5): the sheared neighbor search against brute force,
//! the linear shear profile it sustains, momentum balance across the sheared boundary, and
//! bit-for-bit reproducibility (threads, snapshot restore).

mod common;
use common::*;

use chargedem_core::builder::draw_radii;
use chargedem_core::domain::Domain;
use chargedem_core::electrostatics::cell::{lees_edwards_tilt, Cell};
use chargedem_core::electrostatics::ewald3d::Ewald3d;
use chargedem_core::electrostatics::term::{Method, UpdatePolicy};
use chargedem_core::electrostatics::tune::Accuracy;
use chargedem_core::neighbor::VerletList;
use chargedem_core::state::Kind;
use chargedem_core::system::System;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Brute-force Lees–Edwards minimum image of d = a − b (written independently of the library):
/// n = round(dz/L_z), dz −= n L_z, dx −= n Δ, then the minimum image in x and y.
fn le_vector(d: [f64; 3], lx: f64, ly: f64, lz: f64, delta: f64) -> ([f64; 3], i32) {
    let n = (d[2] / lz).round();
    let mut dx = d[0] - n * delta;
    dx -= lx * (dx / lx).round();
    let dy = d[1] - ly * (d[1] / ly).round();
    ([dx, dy, d[2] - n * lz], n as i32)
}

/// All pairs (i < j) closer than R_i + R_j + `reach_extra` under the sheared minimum image,
/// with their separation vector and z image.
fn brute_pairs(pos: &[[f64; 3]], radius: &[f64], lx: f64, ly: f64, lz: f64, delta: f64, reach_extra: f64) -> Vec<(u32, u32, [f64; 3], i32)> {
    let mut out = Vec::new();
    for i in 0..pos.len() {
        for j in i + 1..pos.len() {
            let d = [pos[i][0] - pos[j][0], pos[i][1] - pos[j][1], pos[i][2] - pos[j][2]];
            let (v, n) = le_vector(d, lx, ly, lz, delta);
            let reach = radius[i] + radius[j] + reach_extra;
            if dot(v, v) < reach * reach {
                out.push((i as u32, j as u32, v, n));
            }
        }
    }
    out
}

fn listed(list: &VerletList, pos: &[[f64; 3]]) -> Vec<(u32, u32, [f64; 3], i32)> {
    let mut v: Vec<_> = (0..list.len())
        .map(|k| {
            let (i, j) = (list.first()[k] as usize, list.second()[k] as usize);
            let s = list.shift(k);
            (i as u32, j as u32, [pos[i][0] - pos[j][0] + s[0], pos[i][1] - pos[j][1] + s[1], pos[i][2] - pos[j][2] + s[2]], list.z_image(k) as i32)
        })
        .collect();
    v.sort_by_key(|p| (p.0, p.1));
    v
}

fn assert_same_pairs(got: &[(u32, u32, [f64; 3], i32)], want: &[(u32, u32, [f64; 3], i32)], tol: f64, what: &str) {
    let g: Vec<(u32, u32)> = got.iter().map(|p| (p.0, p.1)).collect();
    let w: Vec<(u32, u32)> = want.iter().map(|p| (p.0, p.1)).collect();
    assert_eq!(g, w, "{what}: pair sets differ");
    for (a, b) in got.iter().zip(want) {
        assert_eq!(a.3, b.3, "{what}: z image of pair ({}, {})", a.0, a.1);
        for c in 0..3 {
            assert!((a.2[c] - b.2[c]).abs() < tol, "{what}: pair ({}, {}) vector {:?} vs brute force {:?}", a.0, a.1, a.2, b.2);
        }
    }
}

fn random_positions(seed: u64, n: usize, l: [f64; 3]) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let radius = draw_radii(&mut rng, n, RBAR, 0.05);
    let mut pos: Vec<[f64; 3]> = (0..n).map(|_| [rng.gen::<f64>() * l[0], rng.gen::<f64>() * l[1], rng.gen::<f64>() * l[2]]).collect();
    // Grains right at the faces, edges and corners, where the sheared images matter most.
    for k in 0..n.min(16) {
        pos[k][0] = if k % 2 == 0 { 1e-9 } else { l[0] - 1e-9 };
        pos[k][2] = if (k / 2) % 2 == 0 { 1e-9 } else { l[2] - 1e-9 };
        if k >= 8 {
            pos[k][1] = if (k / 4) % 2 == 0 { 1e-9 } else { l[1] - 1e-9 };
        }
    }
    (pos, radius)
}

#[test]
fn sheared_neighbor_list_equals_brute_force_at_any_offset() {
    let mut checked = 0;
    for seed in 0..3u64 {
        for &skin in &[0.05 * RBAR, 0.3 * RBAR] {
            for &(lx, ly, lz) in &[(12.0 * RBAR, 12.0 * RBAR, 11.0 * RBAR), (7.3 * RBAR, 9.0 * RBAR, 13.7 * RBAR), (20.0 * RBAR, 6.0 * RBAR, 6.0 * RBAR)] {
                let (pos, radius) = random_positions(seed, 300, [lx, ly, lz]);
                let kind = vec![Kind::Free; pos.len()];
                // 0, tiny, near L_x/2, just below L_x, and incommensurate values.
                for &f in &[0.0, 1e-12, 0.5 - 1e-9, 0.5, 0.5 + 1e-9, 1.0 - 1e-12, 0.1234567, std::f64::consts::FRAC_1_SQRT_2, 0.93] {
                    let delta = f * lx;
                    let domain = Domain::lees_edwards(lx, ly, lz, 3.0, delta).unwrap();
                    let d = domain.shear_offset();
                    let mut list = VerletList::new(skin);
                    list.build(&pos, &radius, &kind, &domain).unwrap();
                    let brute = brute_pairs(&pos, &radius, lx, ly, lz, d, skin);
                    assert!(brute.iter().any(|p| p.3 != 0), "some pairs must cross the sheared boundary");
                    assert_same_pairs(&listed(&list, &pos), &brute, 1e-12 * lx, &format!("seed={seed} skin={skin} box=({lx},{ly},{lz}) delta/lx={f}"));
                    // Moving Δ on (no rebuild) keeps every listed vector equal to the brute-force one.
                    let moved = d + 0.4 * skin;
                    list.set_offset(moved);
                    let brute_moved = brute_pairs(&pos, &radius, lx, ly, lz, moved, 0.0);
                    let got = listed(&list, &pos);
                    for b in &brute_moved {
                        let g = got.iter().find(|g| (g.0, g.1) == (b.0, b.1)).expect("a touching pair is listed after Δ moved within the skin");
                        assert_eq!(g.3, b.3);
                        for c in 0..3 {
                            assert!((g.2[c] - b.2[c]).abs() < 1e-12 * lx, "moved Δ: {:?} vs {:?}", g.2, b.2);
                        }
                    }
                    checked += 1;
                }
            }
        }
    }
    assert_eq!(checked, 3 * 2 * 3 * 9);
}

/// A frictional granular gas in a Lees–Edwards box: random non-overlapping grains at solid
/// fraction `phi`, velocities u_x = γ̇ (z − L_z/2) plus noise of `noise` [m/s].
fn sheared_gas(n: usize, phi: f64, image_velocity: f64, offset_frac: f64, noise: f64, seed: u64, threads: usize) -> System {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let radius = draw_radii(&mut rng, n, RBAR, 0.05);
    let (lx, ly) = (10.0 * RBAR, 10.0 * RBAR);
    let volume: f64 = radius.iter().map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)).sum();
    let lz = volume / (phi * lx * ly);
    let rate = image_velocity / lz;
    let domain = Domain::lees_edwards(lx, ly, lz, rate, offset_frac * lx).unwrap();
    let mut grains: Vec<(Kind, [f64; 3], [f64; 3], f64)> = Vec::new();
    for &r in &radius {
        'place: loop {
            let x = [rng.gen::<f64>() * lx, rng.gen::<f64>() * ly, rng.gen::<f64>() * lz];
            for g in &grains {
                let d = [x[0] - g.1[0], x[1] - g.1[1], x[2] - g.1[2]];
                let (v, _) = le_vector(d, lx, ly, lz, domain.shear_offset());
                if dot(v, v) < (r + g.3) * (r + g.3) * 1.0001 {
                    continue 'place;
                }
            }
            let v = [rate * (x[2] - 0.5 * lz) + noise * (rng.gen::<f64>() - 0.5), noise * (rng.gen::<f64>() - 0.5), noise * (rng.gen::<f64>() - 0.5)];
            grains.push((Kind::Free, x, v, r));
            break;
        }
    }
    let mut p = params(threads);
    p.dt = 1e-4;
    System::new(state(&grains), domain, p).unwrap()
}

#[test]
fn sheared_contacts_match_brute_force_while_the_offset_moves() {
    // Start just below L_x so that Δ wraps early; check every step that the touching pairs
    // found by the engine are exactly the brute-force sheared touching pairs.
    let mut sys = sheared_gas(250, 0.3, 0.05, 1.0 - 1e-3, 0.01, 7, 1);
    let lx = sys.domain.lx;
    let (ly, lz) = (sys.domain.ly, sys.domain.lz.unwrap());
    let (mut wraps, mut crossings_seen, mut touching_seen) = (0, 0, 0);
    let mut last = sys.domain.shear_offset();
    let builds0 = sys.neighbor_list().builds;
    for _ in 0..1500 {
        sys.step(1).unwrap();
        let d = sys.domain.shear_offset();
        if d < last {
            wraps += 1;
        }
        last = d;
        let pos = sys.state.position.clone();
        let brute = brute_pairs(&pos, &sys.state.radius, lx, ly, lz, d, 0.0);
        let list = sys.neighbor_list();
        let hist = sys.contact_history();
        let got: Vec<(u32, u32, [f64; 3], i32)> = listed(list, &pos).into_iter().filter(|p| {
            let k = (0..list.len()).find(|&k| list.first()[k] == p.0 && list.second()[k] == p.1).unwrap();
            hist.delta_max[k] > 0.0
        }).collect();
        assert_same_pairs(&got, &brute, 1e-12 * lx, &format!("step {} Δ={d:e}", sys.step_count));
        crossings_seen += brute.iter().filter(|p| p.3 != 0).count();
        touching_seen += brute.len();
    }
    let strain_offset = 1500.0 * 1e-4 * 0.05;
    assert!(wraps >= 1, "Δ must have wrapped");
    assert!(strain_offset > 0.5 * lx * 0.2, "Δ must have moved");
    assert!(touching_seen > 1000 && crossings_seen > 50, "contacts {touching_seen}, across the sheared boundary {crossings_seen}");
    assert!(sys.neighbor_list().builds > builds0 + 5, "the list must have been rebuilt");
}

fn profile_slope(sys: &System) -> f64 {
    // Least-squares slope of v_x against z over all grains (mass-weighted, equal masses).
    let n = sys.state.len() as f64;
    let zm: f64 = sys.state.position.iter().map(|p| p[2]).sum::<f64>() / n;
    let vm: f64 = sys.state.velocity.iter().map(|v| v[0]).sum::<f64>() / n;
    let (mut szz, mut szv) = (0.0, 0.0);
    for (p, v) in sys.state.position.iter().zip(&sys.state.velocity) {
        szz += (p[2] - zm) * (p[2] - zm);
        szv += (p[2] - zm) * (v[0] - vm);
    }
    szv / szz
}

#[test]
fn sheared_gas_keeps_the_imposed_linear_profile() {
    // γ̇ L_z = 0.1 m/s; strain γ̇ t ≈ 2.6 over the run.
    let mut sys = sheared_gas(300, 0.3, 0.1, 0.0, 0.01, 11, 1);
    let lz = sys.domain.lz.unwrap();
    let rate = sys.domain.lees_edwards.unwrap().rate;
    let steps = 6000u64;
    let (mut sum, mut samples, mut contacts) = (0.0, 0, 0);
    // Binned profile over the second half: 4 layers in z.
    let mut bins = [(0.0f64, 0usize); 4];
    for s in 0..steps / 20 {
        sys.step(20).unwrap();
        contacts += sys.contact_count();
        if s >= steps / 40 {
            sum += profile_slope(&sys);
            samples += 1;
            for (p, v) in sys.state.position.iter().zip(&sys.state.velocity) {
                let z = p[2].rem_euclid(lz);
                // Unwrapped grains just above L_z carry the image velocity: bring it back.
                let vx = v[0] - ((p[2] / lz).floor()) * rate * lz;
                let b = ((z / lz * 4.0) as usize).min(3);
                bins[b].0 += vx;
                bins[b].1 += 1;
            }
        }
    }
    let slope = sum / samples as f64;
    let strain = rate * steps as f64 * sys.params().dt;
    eprintln!("LE profile: slope {slope:.5e} 1/s vs rate {rate:.5e} 1/s (ratio {:.4}), strain {strain:.2}, contacts sampled {contacts}", slope / rate);
    for (b, (s, c)) in bins.iter().enumerate() {
        let zc = (b as f64 + 0.5) * lz / 4.0;
        eprintln!("  layer {b}: <v_x> = {:.4e} m/s, γ̇ (z − L_z/2) = {:.4e} m/s", s / *c as f64, rate * (zc - 0.5 * lz));
    }
    assert!(strain > 2.0, "strain {strain}");
    assert!(contacts > 2000, "the gas must collide ({contacts} contacts sampled)");
    assert!((slope / rate - 1.0).abs() < 0.05, "profile slope {slope} vs imposed {rate}");
    // The layer means follow the same line (within 10 % of the velocity difference across the box).
    for (b, (s, c)) in bins.iter().enumerate() {
        let zc = (b as f64 + 0.5) * lz / 4.0;
        let want = rate * (zc - 0.5 * lz);
        assert!((s / *c as f64 - want).abs() < 0.1 * rate * lz, "layer {b}: {} vs {want}", s / *c as f64);
    }
}

#[test]
fn momentum_changes_only_by_the_boundary_crossings() {
    let mut sys = sheared_gas(250, 0.3, 0.1, 0.3, 0.01, 3, 1);
    let lz = sys.domain.lz.unwrap();
    let u = sys.domain.image_velocity();
    let momentum = |s: &System| {
        let mut p = [0.0; 3];
        let mut scale = 0.0;
        for i in 0..s.state.len() {
            for c in 0..3 {
                p[c] += s.state.mass[i] * s.state.velocity[i][c];
            }
            scale += s.state.mass[i] * norm(s.state.velocity[i]);
        }
        (p, scale)
    };
    let (p0, scale) = momentum(&sys);
    // Σ m γ̇ L_z n over the crossings (n = +1 leaving through the top, re-entering below).
    let mut transfer = 0.0;
    let mut crossings = 0;
    let mut contacts = 0;
    for _ in 0..4000 {
        let z0: Vec<f64> = sys.state.position.iter().map(|p| p[2]).collect();
        sys.step(1).unwrap();
        contacts += sys.contact_count();
        for i in 0..sys.state.len() {
            let n = ((z0[i] - sys.state.position[i][2]) / lz).round();
            if n != 0.0 {
                crossings += 1;
                transfer += sys.state.mass[i] * u * n;
            }
        }
    }
    let (p1, _) = momentum(&sys);
    let dx = (p1[0] + transfer - p0[0]).abs() / scale;
    let (dy, dz) = ((p1[1] - p0[1]).abs() / scale, (p1[2] - p0[2]).abs() / scale);
    let raw = (p1[0] - p0[0]).abs() / scale;
    eprintln!("LE momentum: {crossings} crossings, raw x change {raw:.3e}, balanced x {dx:.3e}, y {dy:.3e}, z {dz:.3e} (relative to Σ m|v|), contacts {contacts}");
    assert!(crossings > 10, "grains must cross the sheared boundary ({crossings})");
    assert!(contacts > 2000, "the gas must collide ({contacts})");
    assert!(raw > 1e-6, "the crossings must change Σ m v_x visibly ({raw})");
    assert!(dx < 1e-12 && dy < 1e-12 && dz < 1e-12, "momentum drift x {dx}, y {dy}, z {dz}");
}

fn assert_same(a: &System, b: &System) {
    assert_eq!(a.step_count, b.step_count);
    assert_eq!(a.domain.shear_offset().to_bits(), b.domain.shear_offset().to_bits(), "offset");
    for i in 0..a.state.len() {
        for c in 0..3 {
            assert_eq!(a.state.position[i][c].to_bits(), b.state.position[i][c].to_bits(), "position {i},{c}");
            assert_eq!(a.state.velocity[i][c].to_bits(), b.state.velocity[i][c].to_bits(), "velocity {i},{c}");
            assert_eq!(a.state.omega[i][c].to_bits(), b.state.omega[i][c].to_bits(), "omega {i},{c}");
        }
    }
}

#[test]
fn sheared_run_is_bit_identical_with_threads_and_after_restore() {
    let mut one = sheared_gas(300, 0.35, 0.1, 0.9, 0.01, 5, 1);
    let mut two = sheared_gas(300, 0.35, 0.1, 0.9, 0.01, 5, 2);
    one.step(1_537).unwrap();
    two.step(1_537).unwrap();
    assert_same(&one, &two);
    assert!(one.contact_count() > 20, "the gas must be in contact ({})", one.contact_count());
    // Snapshot in the middle of a list's lifetime (Δ moved since the build).
    assert!(one.domain.shear_offset() != one.neighbor_list().build_offset(), "snapshot between rebuilds");
    let snap = one.snapshot();
    assert_eq!(snap.domain.lees_edwards, one.domain.lees_edwards, "the snapshot carries γ̇ and Δ");
    let mut resumed = System::restore(snap, one.params().clone()).unwrap();
    let builds = one.neighbor_list().builds;
    one.step(2_000).unwrap();
    two.step(2_000).unwrap();
    resumed.step(2_000).unwrap();
    assert!(one.neighbor_list().builds > builds + 5);
    assert_same(&one, &two);
    assert_same(&one, &resumed);
}

#[test]
fn lees_edwards_rejects_walls_and_slab_solvers() {
    let domain = Domain::lees_edwards(10.0 * RBAR, 10.0 * RBAR, 10.0 * RBAR, 1.0, 0.0).unwrap();
    let walled = state(&[(Kind::Free, [RBAR * 5.0; 3], [0.0; 3], RBAR), (Kind::WallBottom, [RBAR, RBAR, RBAR], [0.0; 3], RBAR)]);
    assert!(System::new(walled, domain.clone(), params(1)).is_err());
    let mut s = state(&[(Kind::Free, [RBAR * 5.0; 3], [0.0; 3], RBAR), (Kind::Free, [RBAR * 2.0; 3], [0.0; 3], RBAR)]);
    s.charge = vec![1e-12, -1e-12];
    let mut sys = System::new(s, domain, params(1)).unwrap();
    for m in [Method::Ewald2d, Method::Mmm1d] {
        let err = sys.enable_coulomb(m, Accuracy::Relative(1e-4), UpdatePolicy::EveryStep).unwrap_err();
        assert!(format!("{err}").contains("Lees"), "{err}");
    }
}

/// Charges ±q (0.5–1.5 × 3e-14 C, 60 % positive: a net charge) on the grains of `sys`.
fn charge_up(sys: &mut System, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for i in 0..sys.state.len() {
        sys.state.charge[i] = (if i % 5 < 3 { 1.0 } else { -1.0 }) * (0.5 + rng.gen::<f64>()) * 3e-14;
    }
}

fn rel_rms(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    let (mut d, mut n) = (0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        for c in 0..3 {
            d += (x[c] - y[c]) * (x[c] - y[c]);
            n += y[c] * y[c];
        }
    }
    (d / n).sqrt()
}

#[test]
fn charged_sheared_bed_follows_the_offset_with_tilted_p3m() {
    // The mesh cell must follow Δ at each evaluation: compare the forces in use (EveryStep)
    // with the exact Ewald sum on the lattice of the current offset while Δ sweeps more than a
    // period (through wraps at rebuilds and through the remap at L_x/2).
    let mut sys = sheared_gas(150, 0.3, 0.4, 0.3, 0.01, 11, 1);
    charge_up(&mut sys, 12);
    sys.enable_coulomb(Method::P3m, Accuracy::Relative(1e-4), UpdatePolicy::EveryStep).unwrap();
    let (lx, ly, lz) = (sys.domain.lx, sys.domain.ly, sys.domain.lz.unwrap());
    let (mut seen_pos, mut seen_neg) = (false, false);
    for _ in 0..8 {
        sys.step(40).unwrap();
        let tilt = lees_edwards_tilt(sys.domain.shear_offset(), lx);
        seen_pos |= tilt > 0.25 * lx;
        seen_neg |= tilt < -0.25 * lx;
        let (fresh, used) = sys.coulomb_staleness().unwrap();
        let charged = sys.coulomb().unwrap().charged().to_vec();
        let pos: Vec<[f64; 3]> = charged.iter().map(|&i| sys.state.position[i as usize]).collect();
        let q: Vec<f64> = charged.iter().map(|&i| sys.state.charge[i as usize]).collect();
        let cell = Cell::lees_edwards(lx, ly, lz, sys.domain.shear_offset()).unwrap();
        let mut f = vec![[0.0; 3]; pos.len()];
        Ewald3d::with_tolerance(cell.a, 1e-13).unwrap().compute(&pos, &q, &mut f);
        let err = rel_rms(&used, &f);
        println!("t = {:.3e} s, δ/L_x = {:+.3}: rms force error vs tilted Ewald {err:.2e}", sys.time, tilt / lx);
        assert!(err <= 1e-4, "δ/L_x = {}: error {err:e}", tilt / lx);
        assert_eq!(rel_rms(&fresh, &used), 0.0, "EveryStep uses fresh forces");
    }
    assert!(seen_pos && seen_neg, "the offset swept both signs of the tilt");
}

#[test]
fn charged_sheared_run_is_bit_identical_with_threads_and_after_restore() {
    let mk = |threads| {
        // A slow gas and a loose accuracy, so that the relative criterion skips steps.
        let mut s = sheared_gas(200, 0.35, 0.02, 0.45, 0.001, 21, threads);
        charge_up(&mut s, 22);
        s.enable_coulomb(Method::P3m, Accuracy::Relative(1e-2), UpdatePolicy::Auto).unwrap();
        s
    };
    let (mut one, mut two) = (mk(1), mk(2));
    assert!(matches!(one.coulomb().unwrap().state().policy, UpdatePolicy::Relative { .. }), "Auto resolves to Relative");
    one.step(337).unwrap();
    two.step(337).unwrap();
    assert_same(&one, &two);
    let snap = one.snapshot();
    let mut resumed = System::restore(snap, one.params().clone()).unwrap();
    let ev = one.coulomb().unwrap().state().evaluations;
    for s in [&mut one, &mut two, &mut resumed] {
        s.step(500).unwrap();
    }
    let ev = one.coulomb().unwrap().state().evaluations - ev;
    println!("Auto policy: {ev} evaluations in 500 steps");
    assert!(ev > 1 && ev < 250, "the relative criterion skips some steps and evaluates some ({ev})");
    assert_same(&one, &two);
    assert_same(&one, &resumed);
}

/// A sort in a Lees–Edwards box (the cells are periodic in z too, grains wrapped through the
/// top or bottom are images): the same motion by id to rounding — peculiar velocities
/// v − γ̇ (z − L_z/2) x̂, which a wrap through the top or bottom leaves alone, and spins — and
/// a bit-identical continuation from a snapshot of the sorted gas.
#[test]
fn sorting_a_sheared_gas_keeps_its_motion() {
    let mut a = sheared_gas(300, 0.35, 0.1, 0.9, 0.01, 5, 1);
    a.step(1_537).unwrap();
    let mut b = System::restore(a.snapshot(), a.params().clone()).unwrap();
    b.sort_particles().unwrap();
    assert_ne!(a.state.id, b.state.id, "the gas was not in cell order");
    a.step(300).unwrap();
    b.step(300).unwrap();
    let (rate, lz) = (a.domain.lees_edwards.unwrap().rate, a.domain.lz.unwrap());
    let row = |s: &System| {
        let mut r = vec![0; s.state.len()];
        for (k, &id) in s.state.id.iter().enumerate() {
            r[id as usize] = k;
        }
        r
    };
    let (ra, rb) = (row(&a), row(&b));
    let peculiar = |s: &System, k: usize| {
        let (x, v) = (s.state.position[k], s.state.velocity[k]);
        [v[0] - rate * (x[2] - 0.5 * lz), v[1], v[2]]
    };
    let scale = (0..a.state.len()).map(|k| norm(peculiar(&a, k))).fold(0.0, f64::max);
    let spin = a.state.omega.iter().map(|&w| norm(w)).fold(0.0, f64::max);
    for id in 0..ra.len() {
        let (i, j) = (ra[id], rb[id]);
        let (u, w) = (peculiar(&a, i), peculiar(&b, j));
        assert!(norm([u[0] - w[0], u[1] - w[1], u[2] - w[2]]) < 1e-9 * scale, "grain {id}: {u:?} against {w:?}");
        let (p, q) = (a.state.omega[i], b.state.omega[j]);
        assert!(norm([p[0] - q[0], p[1] - q[1], p[2] - q[2]]) < 1e-9 * spin, "grain {id} spin");
    }
    assert_eq!(a.contact_count(), b.contact_count());
    let mut resumed = System::restore(b.snapshot(), b.params().clone()).unwrap();
    b.step(500).unwrap();
    resumed.step(500).unwrap();
    assert_same(&b, &resumed);
}
