//! The periodic spatial sort (`System::sort_particles`, `SystemParams::sort_interval`): the
//! particles go into cell order, the contacts and the Coulomb state follow them by id, the
//! dynamics are those of the unsorted system to rounding, and a sorted run is the same bit for
//! bit with 1 and 2 threads and after a snapshot.

mod common;
use common::*;

use chargedem_core::domain::wrap_coordinate;
use chargedem_core::electrostatics::term::{Method, UpdatePolicy};
use chargedem_core::electrostatics::tune::Accuracy;
use chargedem_core::system::{System, SORT_MIN_PARTICLES};

/// Row of each id in `sys` (ids are 0..n in these beds).
fn rows_by_id(sys: &System) -> Vec<usize> {
    let mut row = vec![usize::MAX; sys.state.len()];
    for (k, &id) in sys.state.id.iter().enumerate() {
        row[id as usize] = k;
    }
    row
}

/// Contacts as (id_a, id_b) with a < b, δ_max [m] and ξ [m], sorted.
fn contacts(sys: &System) -> Vec<(u32, u32, u64, [u64; 3])> {
    let mut c: Vec<_> = sys.snapshot().contacts.iter().map(|&(a, b, d, x)| (a.min(b), a.max(b), d.to_bits(), x.map(f64::to_bits))).collect();
    c.sort_unstable();
    c
}

/// A settled, sheared and charged bed of 400 grains with P3M and the extrapolated update.
fn charged_bed(threads: usize) -> System {
    let (s, d) = charged_walled_bed(400, 14.0, 7, 0.25, 11, 2, 1e-13, 5e-14);
    let mut params = params(threads);
    params.gravity = [0.0, 0.0, -2.0];
    let mut sys = System::new(s, d, params).unwrap();
    sys.set_wall_velocity(0, [-0.01, 0.0, 0.0]);
    sys.set_wall_velocity(1, [0.01, 0.0, -1e-3]);
    sys.step(3000).unwrap();
    let policy = UpdatePolicy::Extrapolated { budget: 2e-5, width: None, max_interval: 8, order: 2 };
    sys.enable_coulomb(Method::P3m, Accuracy::Relative(1e-3), policy).unwrap();
    // Three evaluations or more, so that the extrapolation rows are all in use.
    sys.step(60).unwrap();
    sys
}

#[test]
fn sort_puts_particles_in_cell_order_and_keeps_their_state() {
    let mut a = charged_bed(1);
    assert!(a.contact_count() > 100, "the bed must be in contact ({})", a.contact_count());
    assert!(a.coulomb().unwrap().state().extrapolation.as_ref().is_some_and(|e| !e.older.is_empty()), "all extrapolation rows in use");
    let mut b = System::restore(a.snapshot(), a.params().clone()).unwrap();
    b.sort_particles().unwrap();
    let (ra, rb) = (rows_by_id(&a), rows_by_id(&b));
    assert_ne!(ra, rb, "the prepared bed is not in cell order already");

    // Cell order: the cell (x, y, z) of consecutive particles never decreases. The cell edge is
    // the neighbor list's (2 R_max + skin), the cells counted from 0 on the periodic x and y
    // and from the lowest particle on z, as the list bins them.
    let r_max = b.state.radius.iter().cloned().fold(0.0, f64::max);
    let cutoff = 2.0 * r_max + b.params().skin;
    let (lx, ly) = (b.domain.lx, b.domain.ly);
    let z_lo = b.state.position.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
    let z_hi = b.state.position.iter().map(|p| p[2]).fold(f64::NEG_INFINITY, f64::max);
    let counts = [(lx / cutoff).floor(), (ly / cutoff).floor(), ((z_hi - z_lo) / cutoff).floor().max(1.0)];
    let cell = |p: [f64; 3]| {
        let f = [p[0] / lx * counts[0], p[1] / ly * counts[1], (p[2] - z_lo) / (z_hi - z_lo) * counts[2]];
        [0, 1, 2].map(|d| (f[d].floor().max(0.0) as usize).min(counts[d] as usize - 1))
    };
    let keys: Vec<[usize; 3]> = b.state.position.iter().map(|&p| cell(p)).collect();
    assert!(keys.windows(2).all(|w| w[0] <= w[1]), "particles not in cell order");

    // Every per-particle quantity went with its id; the contacts and their state too.
    for id in 0..ra.len() {
        let (i, j) = (ra[id], rb[id]);
        assert_eq!(a.state.kind[i], b.state.kind[j]);
        assert_eq!(a.state.velocity[i], b.state.velocity[j]);
        assert_eq!(a.state.omega[i], b.state.omega[j]);
        assert_eq!(a.state.force[i], b.state.force[j]);
        assert_eq!(a.state.torque[i], b.state.torque[j]);
        assert_eq!(a.state.external_force[i], b.state.external_force[j]);
        for (u, v) in [(&a.state.radius, &b.state.radius), (&a.state.mass, &b.state.mass), (&a.state.inv_mass, &b.state.inv_mass), (&a.state.inv_inertia, &b.state.inv_inertia), (&a.state.charge, &b.state.charge)] {
            assert_eq!(u[i].to_bits(), v[j].to_bits());
        }
        // Positions: the same, but for the lateral wrap of the sort's rebuild.
        let (p, w) = (a.state.position[i], b.state.position[j]);
        assert_eq!(p[2].to_bits(), w[2].to_bits());
        for (d, period) in [(0, a.domain.lx), (1, a.domain.ly)] {
            assert_eq!(wrap_coordinate(p[d], period).to_bits(), w[d].to_bits(), "position {id}, axis {d}");
        }
    }
    assert_eq!(contacts(&a), contacts(&b));

    // The Coulomb forces in use, by id, are the same bits: the cached forces and the
    // extrapolation rows were reordered, not recomputed.
    let charged_ids = |s: &System| -> Vec<u32> { (0..s.state.len()).filter(|&k| s.state.charge[k] != 0.0).map(|k| s.state.id[k]).collect() };
    let by_id = |s: &System| -> Vec<(u32, [u64; 3])> {
        let mut v: Vec<_> = charged_ids(s).into_iter().zip(s.coulomb().unwrap().applied_forces()).map(|(id, f)| (id, f.map(f64::to_bits))).collect();
        v.sort_unstable();
        v
    };
    assert_eq!(by_id(&a), by_id(&b));

    // The same dynamics, to rounding: the forces are summed in another order.
    a.step(200).unwrap();
    b.step(200).unwrap();
    let (ra, rb) = (rows_by_id(&a), rows_by_id(&b));
    let mut worst: f64 = 0.0;
    for id in 0..ra.len() {
        let (p, q) = (a.state.position[ra[id]], b.state.position[rb[id]]);
        for d in 0..3 {
            // Lateral positions may sit on opposite sides of a periodic seam.
            let period = [a.domain.lx, a.domain.ly, f64::INFINITY][d];
            let mut e = (p[d] - q[d]).abs();
            if period.is_finite() {
                e = e.min(period - e);
            }
            worst = worst.max(e);
        }
    }
    assert!(worst < 1e-9 * RBAR, "sorted and unsorted beds apart by {worst:e} m after 200 steps");
    assert!(worst > 0.0, "the sums are in another order, so the last bits differ");
}

/// Bits of the dynamic state by id.
fn state_by_id(sys: &System) -> Vec<[u64; 9]> {
    let row = rows_by_id(sys);
    row.iter()
        .map(|&k| {
            let (p, v, w) = (sys.state.position[k], sys.state.velocity[k], sys.state.omega[k]);
            [p[0], p[1], p[2], v[0], v[1], v[2], w[0], w[1], w[2]].map(f64::to_bits)
        })
        .collect()
}

/// A bed above [`SORT_MIN_PARTICLES`] sorted every 10 steps: the same bits with 1 and 2
/// threads and across a snapshot taken between sorts, with the P3M term's state reordered at
/// each sort.
#[test]
fn sorted_run_same_bits_with_threads_and_after_snapshot() {
    let bed = |threads: usize| {
        let (s, d) = charged_walled_bed(10_000, 50.0, 25, 0.3, 7, 3, 1e-13, 5e-14);
        let mut params = params(threads);
        params.sort_interval = 10;
        params.gravity = [0.0, 0.0, -2.0];
        let mut sys = System::new(s, d, params).unwrap();
        sys.set_wall_velocity(1, [0.01, 0.0, 0.0]);
        let policy = UpdatePolicy::Extrapolated { budget: 2e-5, width: None, max_interval: 8, order: 2 };
        sys.enable_coulomb(Method::P3m, Accuracy::Relative(1e-3), policy).unwrap();
        sys
    };
    let (mut one, mut two) = (bed(1), bed(2));
    assert!(one.state.len() >= SORT_MIN_PARTICLES);
    let start = one.state.id.clone();
    one.step(15).unwrap();
    two.step(15).unwrap();
    assert_ne!(one.state.id, start, "a sort at step 10");
    let mut resumed = System::restore(one.snapshot(), one.params().clone()).unwrap();
    one.step(20).unwrap();
    two.step(20).unwrap();
    resumed.step(20).unwrap();
    assert!(one.coulomb().unwrap().state().evaluations >= 4);
    assert_eq!(one.state.id, two.state.id);
    assert_eq!(one.state.id, resumed.state.id);
    let reference = state_by_id(&one);
    assert!(reference == state_by_id(&two), "1 and 2 threads differ");
    assert!(reference == state_by_id(&resumed), "the resumed run differs");
}
