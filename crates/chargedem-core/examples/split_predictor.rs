//! Offline check for evaluating the two parts of the Ewald split on their own intervals: how
//! well does the quadratic through the last three evaluations, τ steps apart, predict the
//! real-space part, the mesh part and their sum? `cargo run --release --example split_predictor [ref|small]`
//!
//! The bed is stepped with the Coulomb forces fresh every step; at each step a second P3M
//! solver with the term's parameters computes the two parts at the charges' positions.
//! Errors are rms over the charges and over the steps of each interval, relative to the rms
//! of the whole force.
mod common;

use chargedem_core::electrostatics::p3m::{Geometry, P3m};
use chargedem_core::electrostatics::term::UpdatePolicy;

type Forces = Vec<[f64; 3]>;

fn main() {
    let bed = std::env::args().nth(1).unwrap_or_else(|| "ref".into());
    let steps: usize = std::env::var("SPLIT_STEPS").ok().and_then(|v| v.parse().ok()).unwrap_or(1500);
    let base = if bed == "small" { common::bed::small_bed() } else { common::bed::reference_bed() };
    let mut sys = common::bed::charged(base, UpdatePolicy::EveryStep);
    let (params, lz, charged) = {
        let c = sys.coulomb().unwrap();
        (c.state().params, c.state().lz, c.charged().to_vec())
    };
    let mut p3m = P3m::new(params, Geometry::Slab { lx: sys.domain.lx, ly: sys.domain.ly, lz: Some(lz) }).unwrap();
    let q: Vec<f64> = charged.iter().map(|&i| sys.state.charge[i as usize]).collect();
    sys.step(200).unwrap();
    let n = q.len();
    let (mut real, mut mesh): (Vec<Forces>, Vec<Forces>) = (Vec::with_capacity(steps), Vec::with_capacity(steps));
    let (mut tr, mut tm) = (0.0, 0.0);
    for _ in 0..steps {
        sys.step(1).unwrap();
        let pos: Forces = charged.iter().map(|&i| sys.state.position[i as usize]).collect();
        let (mut r, mut m) = (vec![[0.0; 3]; n], vec![[0.0; 3]; n]);
        let t = std::time::Instant::now();
        p3m.try_compute_parts(&pos, &q, Some(&mut r), None).unwrap();
        tr += t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        p3m.try_compute_parts(&pos, &q, None, Some(&mut m)).unwrap();
        tm += t.elapsed().as_secs_f64();
        real.push(r);
        mesh.push(m);
    }
    let sum: Vec<Forces> = real.iter().zip(&mesh).map(|(r, m)| r.iter().zip(m).map(|(a, b)| [a[0] + b[0], a[1] + b[1], a[2] + b[2]]).collect()).collect();
    let ms = |f: &[Forces]| (f.iter().map(|g| g.iter().map(|a| a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sum::<f64>()).sum::<f64>() / (f.len() * n) as f64).sqrt();
    let rms = ms(&sum);
    println!("{bed}: {n} charges, {steps} steps; rms force {rms:.3e} N, real part {:.3e}, mesh part {:.3e}", ms(&real), ms(&mesh));
    println!("  seconds per evaluation: real {:.3e}, mesh {:.3e}", tr / steps as f64, tm / steps as f64);
    // Error of the degree-d polynomial through f(t0 - jτ), j = 0..=d, at t0 + s, s in 1..=τ
    // (mean over the interval), and at s = τ (what the controller measures).
    let error = |f: &[Forces], tau: usize, degree: usize| {
        let (mut over, mut end, mut count, mut ends) = (0.0, 0.0, 0usize, 0usize);
        let mut t0 = degree * tau;
        while t0 + tau < f.len() {
            for s in 1..=tau {
                let x = s as f64 / tau as f64;
                // Lagrange weights on the nodes 0, -1, ..., -degree.
                let w: Vec<f64> = (0..=degree)
                    .map(|j| (0..=degree).filter(|&k| k != j).map(|k| (x + k as f64) / (k as f64 - j as f64)).product())
                    .collect();
                let fresh = &f[t0 + s];
                let mut e = 0.0;
                for k in 0..n {
                    for d in 0..3 {
                        let pred: f64 = w.iter().enumerate().map(|(j, wj)| wj * f[t0 - j * tau][k][d]).sum();
                        e += (fresh[k][d] - pred).powi(2);
                    }
                }
                over += e;
                count += n;
                if s == tau {
                    end += e;
                    ends += n;
                }
            }
            t0 += tau;
        }
        ((over / count as f64).sqrt() / rms, (end / ends as f64).sqrt() / rms)
    };
    let degrees: Vec<usize> = std::env::var("SPLIT_DEGREES").ok().map_or(vec![2], |v| v.split(',').map(|d| d.parse().unwrap()).collect());
    for &degree in &degrees {
        for tau in [10usize, 25, 35, 50, 75, 100, 150] {
            if (degree + 1) * tau >= steps {
                break;
            }
            let (r, m, s) = (error(&real, tau, degree), error(&mesh, tau, degree), error(&sum, tau, degree));
            println!("  degree {degree} tau {tau:4}: error / F_rms (mean over interval, at its end): real {:.2e} {:.2e}  mesh {:.2e} {:.2e}  sum {:.2e} {:.2e}", r.0, r.1, m.0, m.1, s.0, s.1);
        }
    }
}
