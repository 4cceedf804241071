//! The reference bed for profiling and benches: N = 1000 free grains + 200 wall grains,
//! φ = 0.55, prepared quickly (fast compression with drag, not the study's protocol) and
//! sheared at v_s = 10 for 4000 steps. The prepared snapshot is cached in a small binary
//! file (`target/reference_bed_v1.bin`), so that profiles and benches skip the preparation.

#![allow(dead_code)]

use chargedem_core::builder::{build_walled_bed, height_for_phi, BedParams};
use chargedem_core::domain::Domain;
use chargedem_core::electrostatics::term::{Method, UpdatePolicy};
use chargedem_core::electrostatics::tune::Accuracy;
use chargedem_core::state::{Kind, ParticleState};
use chargedem_core::system::Snapshot;
use chargedem_core::validation::CaseParams;
use chargedem_core::System;
use rand::{Rng, SeedableRng};
use std::io::{Read, Write};

/// Mean radius [m].
pub const RBAR: f64 = 5e-4;

fn prepare(n_free: usize, cells: usize) -> System {
    let l = 2.0 * cells as f64 * RBAR;
    let p = BedParams { n_free, radius_mean: RBAR, radius_rel_sd: 0.05, density: 2400.0, lx: l, ly: l, wall_nx: cells, wall_ny: cells, phi_insert: 0.25, dimension: 3 };
    let (state, domain) = build_walled_bed(&p, 1).expect("bed");
    let radii: Vec<f64> = (0..state.len()).filter(|&i| state.kind[i] == Kind::Free).map(|i| state.radius[i]).collect();
    let target = height_for_phi(&radii, p.lx * p.ly, 0.55);
    let mut params = CaseParams::paper().system_params(1);
    params.drag_time = Some(0.05);
    let mut sys = System::new(state, domain, params).expect("system");
    let speed = 0.02;
    let travel = sys.domain.wall_z[1] - sys.domain.wall_z[0] - 2.0 * RBAR - target;
    let n = (travel / (speed * 5e-5)).ceil() as u64;
    sys.set_wall_velocity(1, [0.0, 0.0, -travel / (n as f64 * 5e-5)]);
    sys.step(n).expect("compress");
    sys.set_wall_velocity(1, [0.0; 3]);
    sys.step(4000).expect("relax");
    sys.set_drag_time(None).unwrap();
    let vw = 10.0 * 2.0 * RBAR;
    sys.set_wall_velocity(0, [-vw, 0.0, 0.0]);
    sys.set_wall_velocity(1, [vw, 0.0, 0.0]);
    sys.step(4000).expect("shear");
    sys
}

struct W(Vec<u8>);
impl W {
    fn f(&mut self, x: f64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn v3(&mut self, v: &[[f64; 3]]) {
        self.u(v.len() as u64);
        v.iter().flatten().for_each(|&x| self.f(x));
    }
    fn v1(&mut self, v: &[f64]) {
        self.u(v.len() as u64);
        v.iter().for_each(|&x| self.f(x));
    }
    fn u(&mut self, x: u64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
}
struct R<'a>(&'a [u8]);
impl R<'_> {
    fn u(&mut self) -> u64 {
        let (a, b) = self.0.split_at(8);
        self.0 = b;
        u64::from_le_bytes(a.try_into().unwrap())
    }
    fn f(&mut self) -> f64 {
        f64::from_bits(self.u())
    }
    fn v3(&mut self) -> Vec<[f64; 3]> {
        (0..self.u()).map(|_| [self.f(), self.f(), self.f()]).collect()
    }
    fn v1(&mut self) -> Vec<f64> {
        (0..self.u()).map(|_| self.f()).collect()
    }
}

fn encode(s: &Snapshot) -> Vec<u8> {
    let mut w = W(Vec::new());
    let st = &s.state;
    w.u(st.len() as u64);
    for i in 0..st.len() {
        w.u(st.id[i] as u64);
        w.u(st.kind[i] as u8 as u64);
    }
    for v in [&st.position, &st.velocity, &st.omega, &st.force, &st.torque, &st.external_force] {
        w.v3(v);
    }
    for v in [&st.radius, &st.mass, &st.inv_mass, &st.inv_inertia, &st.charge] {
        w.v1(v);
    }
    let d = &s.domain;
    for x in [d.lx, d.ly, d.wall_z[0], d.wall_z[1]] {
        w.f(x);
    }
    w.v3(&d.wall_velocity);
    w.f(s.time);
    w.u(s.step);
    w.v3(&s.reference);
    w.u(s.contacts.len() as u64);
    for c in &s.contacts {
        w.u(c.0 as u64);
        w.u(c.1 as u64);
        w.f(c.2);
        w.v3(&[c.3]);
    }
    w.0
}

fn decode(b: &[u8]) -> Snapshot {
    let mut r = R(b);
    let n = r.u() as usize;
    let mut st = ParticleState::default();
    for _ in 0..n {
        st.id.push(r.u() as u32);
        st.kind.push(Kind::from_u8(r.u() as u8).unwrap());
    }
    st.position = r.v3();
    st.velocity = r.v3();
    st.omega = r.v3();
    st.force = r.v3();
    st.torque = r.v3();
    st.external_force = r.v3();
    st.radius = r.v1();
    st.mass = r.v1();
    st.inv_mass = r.v1();
    st.inv_inertia = r.v1();
    st.charge = r.v1();
    let (lx, ly, z0, z1) = (r.f(), r.f(), r.f(), r.f());
    let mut domain = Domain::slab(lx, ly, [z0, z1]).unwrap();
    let wv = r.v3();
    domain.wall_velocity = [wv[0], wv[1]];
    let time = r.f();
    let step = r.u();
    let reference = r.v3();
    let nc = r.u() as usize;
    let contacts = (0..nc).map(|_| (r.u() as u32, r.u() as u32, r.f(), r.v3()[0])).collect();
    Snapshot { state: st, domain, time, step, reference, reference_offset: 0.0, contacts, coulomb: None }
}

/// The prepared, sheared reference bed (mechanics only), from the cache file if present.
pub fn reference_bed() -> System {
    bed(1000, 10)
}

/// The small thin bed of the Python staleness test: N = 300, L = 14 R̄ (7 × 7 wall grains),
/// φ = 0.55 (H ≈ 12 R̄).
pub fn small_bed() -> System {
    bed(300, 7)
}

/// A prepared, sheared bed of `n_free` grains in a box of `cells` × `cells` wall grains
/// (L = 2 cells R̄), from the cache file if present.
pub fn bed(n_free: usize, cells: usize) -> System {
    let dir = std::env::var("CARGO_TARGET_DIR").unwrap_or_else(|_| concat!(env!("CARGO_MANIFEST_DIR"), "/../../target").to_string());
    let name = if (n_free, cells) == (1000, 10) { "reference_bed_v1.bin".to_string() } else { format!("bed_{n_free}_{cells}_v1.bin") };
    let path = std::path::Path::new(&dir).join(name);
    let params = CaseParams::paper().system_params(1);
    if let Ok(mut f) = std::fs::File::open(&path) {
        let mut b = Vec::new();
        f.read_to_end(&mut b).unwrap();
        return System::restore(decode(&b), params).expect("restore");
    }
    let sys = prepare(n_free, cells);
    let snap = sys.snapshot();
    if let Ok(mut f) = std::fs::File::create(&path) {
        f.write_all(&encode(&snap)).unwrap();
    }
    System::restore(snap, params).expect("restore")
}

/// Charges +q/+2q (q = 0.05 pC, fair coin per free grain, fixed seed) on the free grains.
pub fn charge(sys: &mut System) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for i in 0..sys.state.len() {
        if sys.state.kind[i] == Kind::Free {
            sys.state.charge[i] = if rng.gen::<bool>() { 1e-13 } else { 5e-14 };
        }
    }
}

/// The reference bed with charges and the tuned P3M term (1e-4 relative) under `policy`.
pub fn charged_bed(policy: UpdatePolicy) -> System {
    charged(reference_bed(), policy)
}

/// `sys` with charges and the tuned P3M term (1e-4 relative) under `policy`.
pub fn charged(mut sys: System, policy: UpdatePolicy) -> System {
    charge(&mut sys);
    sys.enable_coulomb(Method::P3m, Accuracy::Relative(1e-4), policy).expect("coulomb");
    sys
}
