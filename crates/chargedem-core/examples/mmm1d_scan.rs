//! One MMM1D evaluation of a 2D strip of disks (the quick-2d and reference 2D beds), timed.
//!
//! `cargo run --release --example mmm1d_scan -- [N] [LX_MM] [H_MM] [ACCURACY]`
//! (default 200 disks, L_x = 10 mm, strip height 21 mm, 1e-3): disks of radius 0.5 mm on a
//! jittered grid in the x-z plane (y = 0, so ρ = |Δz|), charges +q/+2q. Prints the tuned
//! parameters, the share of near pairs and the median time of 200 evaluations [ms].

use chargedem_core::electrostatics::line::mmm1d::Mmm1d;
use rand::{Rng, SeedableRng};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: usize = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(200);
    let lx: f64 = a.get(2).and_then(|s| s.parse::<f64>().ok()).unwrap_or(10.0) * 1e-3;
    let h: f64 = a.get(3).and_then(|s| s.parse::<f64>().ok()).unwrap_or(21.0) * 1e-3;
    let acc: f64 = a.get(4).and_then(|s| s.parse().ok()).unwrap_or(1e-3);
    let r = 0.5e-3;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut rnd = || rng.gen::<f64>();
    // A jittered grid (random insertion cannot reach the bed's area fraction).
    let cols = ((n as f64 * lx / h).sqrt().ceil() as usize).max(1);
    let rows = n.div_ceil(cols);
    let (dx, dz) = (lx / cols as f64, (h - 2.0 * r) / rows as f64);
    let pos: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let (c, w) = ((i % cols) as f64, (i / cols) as f64);
            [(c + 0.5 + 0.2 * (rnd() - 0.5)) * dx, 0.0, r + (w + 0.5 + 0.2 * (rnd() - 0.5)) * dz]
        })
        .collect();
    let q: Vec<f64> = (0..n).map(|i| if i % 2 == 0 { 5e-14 } else { 1e-13 }).collect();
    let (mut m, pred) = Mmm1d::tune(acc, &pos, &q, lx).expect("tune");
    let p = m.params();
    let rs = p.switch_radius;
    let mut near = 0usize;
    for i in 0..n {
        for j in (i + 1)..n {
            if (pos[i][2] - pos[j][2]).powi(2) < rs * rs {
                near += 1;
            }
        }
    }
    let pairs = n * (n - 1) / 2;
    println!("N {n}, L_x {lx:.4} m, H {h:.4} m, accuracy {acc:e}: {p:?}, predicted {pred:.2e}, work {:?}", m.work());
    println!("near pairs {near} of {pairs} ({:.0} %)", 100.0 * near as f64 / pairs as f64);
    let mut f = vec![[0.0; 3]; n];
    let mut t = Vec::new();
    for _ in 0..200 {
        let t0 = std::time::Instant::now();
        m.compute(&pos, &q, &mut f);
        t.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    t.sort_by(|a, b| a.partial_cmp(b).unwrap());
    println!("median {:.3} ms per evaluation ({:.1} ns per pair)", t[100], t[100] * 1e6 / pairs as f64);
}
