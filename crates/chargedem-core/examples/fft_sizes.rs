//! Cost of the P3M mesh transforms by mesh shape: one forward r2c and three c2r inverses
//! ([`Fft3d`], as in one P3M evaluation) with the middle half of the z-planes holding
//! charge (a slab in a box 2.3× its height), and single 1D complex transforms (batches of 16, as the
//! column passes) for every 7-smooth length 8…100.
//! Used to check which prime factors `fft_friendly` should allow.
//!
//! `cargo run --release --example fft_sizes -- [MX,MY,MZ ...]` (default: a fixed list).

use chargedem_core::electrostatics::p3m::fft3d::Fft3d;
use rustfft::num_complex::Complex64;
use rustfft::FftPlanner;
use std::hint::black_box;
use std::time::Instant;

/// Median over `reps` samples of the time per call of `f` (each sample `inner` calls) [s].
fn median<F: FnMut()>(reps: usize, inner: usize, mut f: F) -> f64 {
    let mut s: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..inner {
                f();
            }
            t.elapsed().as_secs_f64() / inner as f64
        })
        .collect();
    s.sort_by(|a, b| a.partial_cmp(b).unwrap());
    s[reps / 2]
}

fn main() {
    let args: Vec<[usize; 3]> = std::env::args()
        .skip(1)
        .filter_map(|a| {
            let v: Vec<usize> = a.split(',').filter_map(|x| x.parse().ok()).collect();
            (v.len() == 3).then(|| [v[0], v[1], v[2]])
        })
        .collect();
    let shapes = if args.is_empty() {
        vec![[20, 20, 40], [20, 20, 42], [20, 20, 45], [20, 20, 48], [24, 24, 48], [21, 21, 42], [24, 24, 56], [25, 25, 50], [27, 27, 54]]
    } else {
        args
    };
    for m in shapes {
        let mut fft = Fft3d::new(m);
        let n = m[0] * m[1] * m[2];
        let planes: Vec<bool> = (0..m[2]).map(|z| 4 * z >= m[2] && 4 * z < 3 * m[2]).collect();
        let mut data: Vec<f64> = (0..n).map(|i| if planes[i / (m[0] * m[1])] { ((i * 7919) % 13) as f64 - 6.0 } else { 0.0 }).collect();
        let mut spec = vec![Complex64::new(0.0, 0.0); fft.spectrum_len()];
        let mut e = [spec.clone(), spec.clone(), spec.clone()];
        let mut acc = 0.0;
        let t = median(15, 20, || {
            fft.forward(&mut data, &mut spec, &planes);
            for s in e.iter_mut() {
                s.copy_from_slice(&spec);
                fft.inverse_rows(s, &planes, |_, row| acc += row[0]);
            }
        });
        black_box(acc);
        let per_point = t / (n as f64 * (n as f64).log2()) * 1e9;
        println!("mesh {m:?}: fwd + 3 inv {:.3} ms ({per_point:.2} ns per point·log2)", t * 1e3);
    }
    let mut planner = FftPlanner::<f64>::new();
    // Every 7-smooth length 8…100; the best of three passes over the list (load noise).
    let smooth = |n: usize| [2, 3, 5, 7].iter().fold(n, |mut r, &f| {
        while r % f == 0 {
            r /= f;
        }
        r
    }) == 1;
    let lens: Vec<usize> = (8..=100).filter(|&n| smooth(n)).collect();
    let mut best = vec![f64::INFINITY; lens.len()];
    for _ in 0..3 {
        for (b, &len) in best.iter_mut().zip(&lens) {
            let f = planner.plan_fft_forward(len);
            let batch = 16;
            let mut buf = vec![Complex64::new(1.0, 0.5); len * batch];
            let mut scratch = vec![Complex64::new(0.0, 0.0); f.get_inplace_scratch_len()];
            *b = b.min(median(9, 200, || f.process_with_scratch(&mut buf, &mut scratch)) / batch as f64);
        }
    }
    for (&len, &per) in lens.iter().zip(&best) {
        println!("1D complex length {len:3}: {:.1} ns per transform, {:.2} ns per point·log2", per * 1e9, per / (len as f64 * (len as f64).log2()) * 1e9);
    }
}
