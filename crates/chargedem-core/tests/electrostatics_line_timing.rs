//! Timing of MMM1D for the brief's target: 400 charges, 1e-4 relative rms force error,
//! one thread. Prints wall and CPU time per evaluation (CPU time of this thread from
//! /proc/thread-self/stat, so a loaded machine does not inflate it) and checks the CPU
//! time against a generous ceiling (5 ms, five times the 1 ms target: a gross-regression
//! guard; the measured value is printed).

use chargedem_core::electrostatics::line::mmm1d::Mmm1d;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const RBAR: f64 = 5e-4;
const Q: f64 = 5e-14;

/// CPU time of the calling thread [s] (utime + stime, clock ticks of 10 ms).
fn thread_cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/thread-self/stat").unwrap_or_default();
    let rest = s.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    if f.len() < 13 {
        return f64::NAN;
    }
    (f[11].parse::<f64>().unwrap_or(f64::NAN) + f[12].parse::<f64>().unwrap_or(f64::NAN)) / 100.0
}

#[test]
#[ignore = "timing harness (speed is measured by chargedem bench, not by tests); run with --release -- --ignored --nocapture"]
fn mmm1d_timing_400_charges() {
    let (lx, h) = (40.0 * RBAR, 20.0 * RBAR);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut pos: Vec<[f64; 3]> = Vec::new();
    while pos.len() < 400 {
        let p = [rng.gen::<f64>() * lx, rng.gen::<f64>() * h, 0.0];
        if pos.iter().all(|o| {
            let dx = (p[0] - o[0]) - lx * ((p[0] - o[0]) / lx).round();
            dx * dx + (p[1] - o[1]).powi(2) >= RBAR * RBAR
        }) {
            pos.push(p);
        }
    }
    let q: Vec<f64> = (0..400).map(|_| if rng.gen::<bool>() { 2.0 * Q } else { Q }).collect();
    for acc in [1e-3, 1e-4, 1e-5] {
        let t = std::time::Instant::now();
        let (mut m, pred) = Mmm1d::tune(acc, &pos, &q, lx).unwrap();
        let t_tune = t.elapsed().as_secs_f64();
        let mut f = vec![[0.0; 3]; 400];
        m.compute(&pos, &q, &mut f);
        let reps = 400;
        let t = std::time::Instant::now();
        let c0 = thread_cpu_seconds();
        let mut e = 0.0;
        for _ in 0..reps {
            e += m.compute(&pos, &q, &mut f);
        }
        let dt_cpu = (thread_cpu_seconds() - c0) / reps as f64;
        let dt = t.elapsed().as_secs_f64() / reps as f64;
        println!(
            "N = 400, acc {acc:e}: {:.3} ms CPU ({:.3} ms wall) per evaluation (tune {:.1} ms), predicted {pred:.2e}, {:?}, work {:?} (E = {e:e})",
            dt_cpu * 1e3,
            dt * 1e3,
            t_tune * 1e3,
            m.params(),
            m.work()
        );
        assert!(dt_cpu < 5e-3, "{:.3} ms CPU per evaluation", dt_cpu * 1e3);
    }
}
