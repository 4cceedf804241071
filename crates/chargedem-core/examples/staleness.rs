//! Staleness of the cached Coulomb forces under an update policy, and steps per evaluation.
//! `cargo run --release --example staleness -- [ref|small] [auto|extrap|extrap1|extrap2|extrap1-mf|extrap2-mf|old|every|rel C_PAIR C_Z]`
//! (`extrapN`: order N, no mean-field split, as `AutoExtrapolated` resolves; `-mf`: with the
//! split of `Relative`, fresh mean field every step)
//!
//! After a 200-step warm-up the bed is stepped 40 times by a random 1–40 steps (fixed seed);
//! after each, staleness = rms|F_cached − F_fresh| / rms|F_fresh| over the charges.
//! `STALENESS_HALF_BUDGET=1`: `extrap` with the budget of sessions 10–20 (half the target);
//! `STALENESS_EXACT=1`: also the error against the exact 2D Ewald forces.
//! `old` is the previous Auto rule (largest absolute displacement ½ ΔF d/F_near); `rel`
//! scales the pair and z limits of the current Auto rule by C_PAIR/AUTO_PAIR and C_Z/AUTO_Z.

mod common;

use chargedem_core::electrostatics::term::{auto_policy, UpdatePolicy, AUTO_PAIR, AUTO_WIDTH, AUTO_Z};
use rand::{Rng, SeedableRng};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let bed = args.get(1).map(String::as_str).unwrap_or("ref");
    let mode = args.get(2).map(String::as_str).unwrap_or("auto");
    let base = if bed == "small" { common::bed::small_bed() } else { common::bed::reference_bed() };
    let sys = common::bed::charged(base, UpdatePolicy::EveryStep);
    let c = sys.coulomb().unwrap();
    let target = c.report().unwrap().target_newton;
    let (charged, st) = (c.charged().to_vec(), c.state().clone());
    let pos: Vec<[f64; 3]> = charged.iter().map(|&i| sys.state.position[i as usize]).collect();
    let q: Vec<f64> = charged.iter().map(|&i| sys.state.charge[i as usize]).collect();
    let auto = auto_policy(target, &pos, &q, &sys.domain);
    let policy = match mode {
        "every" => UpdatePolicy::EveryStep,
        m if m == "auto" || m.starts_with("extrap") => auto,
        "old" => {
            let n = q.len() as f64;
            let h = pos.iter().map(|p| p[2]).fold(f64::NEG_INFINITY, f64::max) - pos.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
            let d = (sys.domain.lx * sys.domain.ly * h / n).cbrt();
            let f_near = chargedem_core::units::K_E * q.iter().map(|x| x * x).sum::<f64>() / n / (d * d);
            UpdatePolicy::Displacement(0.5 * target * d / f_near)
        }
        _ => {
            let (cp, cz): (f64, f64) = (args[3].parse().unwrap(), args[4].parse().unwrap());
            let cw: f64 = args.get(5).map_or(AUTO_WIDTH, |a| a.parse().unwrap());
            match auto {
                UpdatePolicy::Relative { pair, z, width } => UpdatePolicy::Relative { pair: pair * cp / AUTO_PAIR, z: z * cz / AUTO_Z, width: width * cw / AUTO_WIDTH },
                _ => unreachable!(),
            }
        }
    };
    // Same tuned solver, new policy: restore from the term's state with the policy swapped.
    let mut sys = if let Some(variant) = mode.strip_prefix("extrap") {
        let mut sys = common::bed::charged(if bed == "small" { common::bed::small_bed() } else { common::bed::reference_bed() }, UpdatePolicy::AutoExtrapolated);
        if std::env::var("STALENESS_HALF_BUDGET").is_ok_and(|v| v == "1") {
            // The budget before session 21: half the target, whatever the solver's error.
            let r = *sys.coulomb().unwrap().report().unwrap();
            let s = r.predicted_rms_error_newton / r.target_newton;
            let mut snap = sys.snapshot();
            let cs = snap.coulomb.as_mut().unwrap();
            if let UpdatePolicy::Extrapolated { budget, width, max_interval, order } = cs.policy {
                cs.policy = UpdatePolicy::Extrapolated { budget: 0.5 * budget / (1.0 - s * s).sqrt(), width, max_interval, order };
            }
            sys = chargedem_core::System::restore(snap, sys.params().clone()).unwrap();
        }
        if variant.is_empty() {
            sys
        } else {
            // extrap1 / extrap2 [-mf]: the resolved policy with that order (and the mean-field split).
            let mut snap = sys.snapshot();
            let mut cs = snap.coulomb.take().unwrap();
            if let UpdatePolicy::Extrapolated { budget, width, max_interval, .. } = cs.policy {
                let order = if variant.starts_with('1') { 1 } else { 2 };
                let split = match auto {
                    UpdatePolicy::Relative { width, .. } => Some(width),
                    _ => None,
                };
                let width = if variant.ends_with("-mf") { split } else { width };
                cs.policy = UpdatePolicy::Extrapolated { budget, width, max_interval, order };
            }
            snap.coulomb = Some(cs);
            chargedem_core::System::restore(snap, sys.params().clone()).unwrap()
        }
    } else {
        let mut snap = sys.snapshot();
        let mut cs = st;
        cs.policy = policy;
        snap.coulomb = Some(cs);
        chargedem_core::System::restore(snap, sys.params().clone()).unwrap()
    };
    // STALENESS_VS: shear at that v_s (in units of 2R̄/s, the bed was prepared at 10) with a
    // 4000-step warm-up; STALENESS_PROBES: number of probes (default 40).
    let vs: f64 = std::env::var("STALENESS_VS").ok().and_then(|v| v.parse().ok()).unwrap_or(10.0);
    let probes: usize = std::env::var("STALENESS_PROBES").ok().and_then(|v| v.parse().ok()).unwrap_or(40);
    if vs != 10.0 {
        let vw = vs * 2.0 * common::bed::RBAR;
        sys.set_wall_velocity(0, [-vw, 0.0, 0.0]);
        sys.set_wall_velocity(1, [vw, 0.0, 0.0]);
        sys.step(4000).unwrap();
    }
    sys.step(200).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (ev0, steps0) = { let s = sys.coulomb().unwrap().state(); (s.evaluations, s.steps) };
    let mut worst: f64 = 0.0;
    let mut sum = 0.0;
    // STALENESS_EXACT=1: also the error of the forces in use against the exact 2D Ewald sum
    // (the solver's error and the staleness together).
    let exact_probe = std::env::var("STALENESS_EXACT").is_ok_and(|v| v == "1");
    let (mut worst_total, mut sum_total): (f64, f64) = (0.0, 0.0);
    let t0 = std::time::Instant::now();
    let mut stepped = 0;
    let mut tstep = 0.0;
    for _ in 0..probes {
        let k = rng.gen_range(1..=40);
        let ts = std::time::Instant::now();
        sys.step(k).unwrap();
        tstep += ts.elapsed().as_secs_f64();
        stepped += k;
        let (fresh, cached) = sys.coulomb_staleness().unwrap();
        let num: f64 = fresh.iter().zip(&cached).map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>()).sum();
        let den: f64 = fresh.iter().map(|a| a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sum();
        let s = (num / den).sqrt();
        worst = worst.max(s);
        sum += s;
        if exact_probe {
            let c = sys.coulomb().unwrap();
            let pos: Vec<[f64; 3]> = c.charged().iter().map(|&i| sys.state.position[i as usize]).collect();
            let mut exact = vec![[0.0; 3]; q.len()];
            chargedem_core::electrostatics::ewald2d::Ewald2d::with_tolerance(sys.domain.lx, sys.domain.ly, 1e-12).unwrap().compute(&pos, &q, &mut exact);
            let num: f64 = exact.iter().zip(&cached).map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>()).sum();
            let den: f64 = exact.iter().map(|a| a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sum();
            let e = (num / den).sqrt();
            worst_total = worst_total.max(e);
            sum_total += e;
        }
    }
    let _ = t0;
    let s = sys.coulomb().unwrap().state();
    let ev = s.evaluations - ev0 - 40; // minus the 40 staleness probes? (fresh_forces does not count)
    let _ = ev;
    let evals = s.evaluations - ev0;
    println!(
        "{bed} {mode}: policy {:?}\n  worst staleness {:.2e}, mean {:.2e} (target 1e-4); {} evaluations in {} steps = {:.1} steps/evaluation; {:.0} steps/s",
        s.policy, worst, sum / probes as f64, evals, s.steps - steps0, (s.steps - steps0) as f64 / evals.max(1) as f64, stepped as f64 / tstep
    );
    if let Some(r) = sys.coulomb().unwrap().report() {
        println!("  P3M predicted error {:.2e} of the rms force (tuner)", r.predicted_rms_error_newton / r.rms_force_newton);
    }
    if exact_probe {
        println!("  against the exact 2D Ewald forces: worst {worst_total:.2e}, mean {:.2e}", sum_total / probes as f64);
    }
}
