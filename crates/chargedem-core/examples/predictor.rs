//! Offline check of force predictors for infrequent Coulomb updates: how far are the forces
//! held since an evaluation τ steps ago, or extrapolated linearly from the last two, from the
//! fresh forces? `cargo run --release --example predictor`
mod common;

use chargedem_core::electrostatics::term::UpdatePolicy;

fn main() {
    let base = common::bed::reference_bed();
    let mut sys = common::bed::charged(base, UpdatePolicy::EveryStep);
    sys.step(200).unwrap();
    let steps = 600;
    let mut f: Vec<Vec<[f64; 3]>> = Vec::with_capacity(steps);
    for _ in 0..steps {
        sys.step(1).unwrap();
        f.push(sys.coulomb().unwrap().applied_forces());
    }
    let n = f[0].len();
    let rms2: f64 = f.iter().map(|g| g.iter().map(|a| a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sum::<f64>()).sum::<f64>() / (steps * n) as f64;
    for tau in [5usize, 10, 25, 50, 100] {
        let (mut hold, mut lin, mut quad, mut count) = (0.0, 0.0, 0.0, 0usize);
        let mut t0 = 2 * tau + 1;
        while t0 + tau <= steps {
            for s in 1..tau {
                let fresh = &f[t0 + s - 1];
                let (a, b, c) = (&f[t0 - 1], &f[t0 - 1 - tau], &f[t0 - 1 - 2 * tau]);
                let x = s as f64 / tau as f64;
                for k in 0..n {
                    for d in 0..3 {
                        let h = a[k][d];
                        let l = a[k][d] + (a[k][d] - b[k][d]) * x;
                        // Newton form through the last three evaluations.
                        let q = l + 0.5 * x * (x + 1.0) * (a[k][d] - 2.0 * b[k][d] + c[k][d]);
                        hold += (fresh[k][d] - h).powi(2);
                        lin += (fresh[k][d] - l).powi(2);
                        quad += (fresh[k][d] - q).powi(2);
                    }
                }
                count += n;
            }
            t0 += tau;
        }
        let r = |e: f64| (e / count as f64 / rms2).sqrt();
        println!("tau {tau:4} steps: rms staleness / F_rms  hold {:.2e}  linear {:.2e}  quadratic {:.2e}", r(hold), r(lin), r(quad));
    }
}
