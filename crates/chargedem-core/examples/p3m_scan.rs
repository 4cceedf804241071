//! One Coulomb evaluation of the charged reference bed (1000 charges +q/+2q, φ = 0.55), timed
//! by part, for the tuned setting and for a scan of (order, r_c) settings, each with its
//! error measured against the 2D Ewald sum.
//!
//! `cargo run --release --example p3m_scan -- [ACCURACY] [scan]` (default 1e-4). Prints the
//! tuner's choice, then per setting: α, r_c, mesh, order, predicted and measured relative rms
//! error, and the median of 40 evaluations split into real space / assignment / FFT /
//! interpolation [ms]. Used to calibrate the tuner's cost model (`tune.rs`).
//!
//! `-- [ACCURACY] profile`: 3000 (`P3M_EVALS`) evaluations (forces only, as in a run) of the tuned setting
//! (a profiler target), with the time of each stage; with `P3M_FLUSH_KB=K` in the environment,
//! K KiB of other memory are streamed through before each evaluation (cold caches, as after the
//! mechanics steps of a run); with `P3M_REBUILD=1` each evaluation rebuilds the real-space pair
//! list. In every mode `P3M_SHUFFLE=1` puts the charges
//! in a random order (as the ids of a long-sheared bed are, not sorted by space), and
//! `P3M_BED=FILE` reads the charges of another bed ("lx ly [span]", then "x y z q" per line,
//! SI; span: the wall distance, tuned as a run's Coulomb term is).
//! `P3M_TILE=K` tiles the bed K × K times in x and y (N = 1000 K²; `KXxKY` for K_X × K_Y); `P3M_THREADS=T` runs the
//! profiled solver on a pool of T threads; `P3M_SORT=1` puts the charges in neighbor-cell
//! order, as a run's periodic sort does; `P3M_SET=ORDER,RC_MM,MX,MY,MZ` profiles that
//! setting instead of the tuned one (α scaled as 1/r_c), with both predicted errors (no
//! Ewald reference, so it works on tiled beds too).
//! `-- [ACCURACY] ad`: the tuned setting with the other differentiation, then ik against
//! analytical differentiation on four meshes and orders 4–7 at the tuned α and r_c, each with
//! the net force, the closed-form (ik) and aliasing-sum k-space estimates and the measured error.
//! `-- [ACCURACY] ab ORDER,RC_MM,MX,MY,MZ[,LZ_MM]`: the tuned setting against the given one
//! (α scaled as 1/r_c from the tuned α; in a box of height LZ_MM if given), first their
//! measured errors, then in alternating blocks of 200 evaluations, so that both see the same
//! machine; prints the medians over blocks and their ratio.

mod common;

use chargedem_core::electrostatics::ewald2d::Ewald2d;
use chargedem_core::electrostatics::p3m::{Differentiation, Geometry, P3m, P3mParams, Precision, Timings};
use chargedem_core::electrostatics::tune::{estimated_cost, predicted_error, tune, tune_slab_spanning, Accuracy};
use chargedem_core::domain::{wrap_coordinate, Domain};
use chargedem_core::neighbor::VerletList;
use chargedem_core::state::Kind;

fn rms(f: &[[f64; 3]]) -> f64 {
    (f.iter().map(|v| v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sum::<f64>() / f.len() as f64).sqrt()
}

/// User plus system CPU time of this process [s] (from /proc/self/stat, 10 ms ticks).
fn cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let tail = s.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = tail.split_whitespace().collect();
    // Fields 14 and 15 (utime, stime) are the 12th and 13th after the command name.
    let tick = |k: usize| f.get(k).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

fn time(p: &mut P3m, pos: &[[f64; 3]], q: &[f64], reps: usize) -> (Vec<[f64; 3]>, Timings, f64) {
    let mut f = vec![[0.0; 3]; pos.len()];
    p.compute(pos, q, &mut f);
    let mut parts = Vec::new();
    let mut totals = Vec::new();
    for _ in 0..reps {
        let t = std::time::Instant::now();
        // Forces only, as in a run (the forces returned are those of the first call).
        p.try_compute_forces(pos, q, &mut f).expect("p3m");
        totals.push(t.elapsed().as_secs_f64());
        parts.push(p.timings());
    }
    let mut idx: Vec<usize> = (0..reps).collect();
    idx.sort_by(|&a, &b| totals[a].partial_cmp(&totals[b]).unwrap());
    let mid = idx[reps / 2];
    (f, parts[mid], totals[mid])
}

fn main() {
    let acc: f64 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(1e-4);
    let scan = std::env::args().any(|a| a == "scan");
    let mut sys = common::bed::reference_bed();
    common::bed::charge(&mut sys);
    let (mut pos, mut q): (Vec<[f64; 3]>, Vec<f64>) = (Vec::new(), Vec::new());
    for i in 0..sys.state.len() {
        if sys.state.kind[i] == Kind::Free {
            pos.push(sys.state.position[i]);
            q.push(sys.state.charge[i]);
        }
    }
    if std::env::var("P3M_SHUFFLE").is_ok_and(|v| v == "1") {
        // P3M_SHUFFLE=1: the charges in a random order (as the ids of a sheared bed are).
        use rand::{seq::SliceRandom, SeedableRng};
        let mut idx: Vec<usize> = (0..pos.len()).collect();
        idx.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
        (pos, q) = (idx.iter().map(|&i| pos[i]).collect(), idx.iter().map(|&i| q[i]).collect());
    }
    let (mut lx, mut ly) = (sys.domain.lx, sys.domain.ly);
    let mut wall_z = sys.domain.wall_z;
    let mut span = 0.0;
    if let Ok(path) = std::env::var("P3M_BED") {
        // P3M_BED=FILE: the charges of another bed instead ("lx ly [span]" [m], then "x y z q"
        // per line [m, C]), e.g. the beds of `chargedem bench --n N`; with the span between the
        // walls, tuned as a run's Coulomb term is (`tune_slab_spanning`).
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("P3M_BED={path}: {e}"));
        let mut lines = text.lines();
        let head: Vec<f64> = lines.next().expect("P3M_BED: header 'lx ly [span]'").split_whitespace().map(|v| v.parse().expect("P3M_BED: lx ly [span], numbers [m]")).collect();
        assert!(head.len() >= 2, "P3M_BED={path}: the header needs 'lx ly [span]' [m], got {head:?}");
        (lx, ly) = (head[0], head[1]);
        span = head.get(2).copied().unwrap_or(0.0);
        (pos, q) = (Vec::new(), Vec::new());
        for line in lines.filter(|l| !l.trim().is_empty()) {
            let v: Vec<f64> = line.split_whitespace().map(|v| v.parse().expect("P3M_BED: x y z q")).collect();
            assert!(v.len() == 4, "P3M_BED={path}: each charge line is 'x y z q' [m, C], got {line:?}");
            pos.push([v[0], v[1], v[2]]);
            q.push(v[3]);
        }
        let (lo, hi) = pos.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p[2]), b.max(p[2])));
        wall_z = [lo - 1e-3, hi + 1e-3];
    }
    // P3M_TILE=K: the bed tiled K × K times in x, y (N = 1000 K², as `chargedem bench --n`
    // does with the prepared bed); the pair count below is then skipped (O(N²)).
    // P3M_TILE=KXxKY: a K_X × K_Y tiling (N = 10⁴ is 2 × 5 in `chargedem bench`).
    let (tx, ty): (usize, usize) = match std::env::var("P3M_TILE") {
        Ok(v) => match v.split_once('x') {
            Some((a, b)) => (a.parse().expect("P3M_TILE=KXxKY"), b.parse().expect("P3M_TILE=KXxKY")),
            None => {
                let k = v.parse().expect("P3M_TILE=K");
                (k, k)
            }
        },
        Err(_) => (1, 1),
    };
    let tiles = tx * ty;
    if tiles > 1 {
        let (p0, q0) = (pos.clone(), q.clone());
        (pos, q) = (Vec::new(), Vec::new());
        for cy in 0..ty {
            for cx in 0..tx {
                pos.extend(p0.iter().map(|p| [p[0] + cx as f64 * lx, p[1] + cy as f64 * ly, p[2]]));
                q.extend_from_slice(&q0);
            }
        }
        (lx, ly) = (tx as f64 * lx, ty as f64 * ly);
    }
    if std::env::var("P3M_SORT").is_ok_and(|v| v == "1") {
        // P3M_SORT=1: the charges in the order a run keeps them in, the neighbor list's cell
        // order (`VerletList::cell_order`, as `System::sort_particles` uses it).
        let domain = Domain::slab(lx, ly, wall_z).expect("slab");
        let wrapped: Vec<[f64; 3]> = pos.iter().map(|&p| [wrap_coordinate(p[0], lx), wrap_coordinate(p[1], ly), p[2]]).collect();
        let r_max = sys.state.radius.iter().cloned().fold(0.0, f64::max);
        let order = VerletList::new(sys.params().skin).cell_order(&wrapped, &vec![r_max; pos.len()], &domain).expect("cells").to_vec();
        (pos, q) = (order.iter().map(|&i| pos[i as usize]).collect(), order.iter().map(|&i| q[i as usize]).collect());
    }
    let mut rep = if span > 0.0 {
        tune_slab_spanning(Accuracy::Relative(acc), &pos, &q, lx, ly, span).expect("tune")
    } else {
        tune(Accuracy::Relative(acc), &pos, &q, &Geometry::slab(lx, ly)).expect("tune")
    };
    // P3M_PRECISION=single|double: the tuned setting's mesh precision overridden.
    if let Ok(v) = std::env::var("P3M_PRECISION") {
        rep.params.precision = Precision::from_name(&v).expect("P3M_PRECISION");
    }
    println!("tuned: {:?}\n  geometry {:?}\n  predicted {:.2e} (real {:.2e} k {:.2e} gap {:.2e} N), model cost {:.3} ms", rep.params, rep.geometry, rep.predicted_relative, rep.predicted_real_space_newton, rep.predicted_kspace_newton, rep.predicted_gap_newton, rep.estimated_cost_seconds * 1e3);
    // Pairs within r_c (minimum image in x, y; r_c < L/2): the real-space work.
    let rc = rep.params.r_cut;
    let mut pairs = 0usize;
    for i in 0..if tiles > 1 { 0 } else { pos.len() } {
        for j in i + 1..pos.len() {
            let mut d = [pos[i][0] - pos[j][0], pos[i][1] - pos[j][1], pos[i][2] - pos[j][2]];
            d[0] -= lx * (d[0] / lx).round();
            d[1] -= ly * (d[1] / ly).round();
            pairs += (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < rc * rc) as usize;
        }
    }
    println!("  {pairs} pairs within r_c = {:.3} mm ({:.1} per charge)", rc * 1e3, 2.0 * pairs as f64 / pos.len() as f64);
    let args: Vec<String> = std::env::args().collect();
    if let Some(k) = args.iter().position(|a| a == "ab") {
        let v: Vec<f64> = args.get(k + 1).expect("ab needs ORDER,RC_MM,MX,MY,MZ[,LZ_MM]").split(',').map(|x| x.parse().expect("a number")).collect();
        assert!(v.len() == 5 || v.len() == 6, "ab needs ORDER,RC_MM,MX,MY,MZ[,LZ_MM]");
        let rc = v[1] * 1e-3;
        let other = P3mParams { alpha: rep.params.alpha * rep.params.r_cut / rc, r_cut: rc, mesh: [v[2] as usize, v[3] as usize, v[4] as usize], order: v[0] as usize, differentiation: rep.params.differentiation, precision: rep.params.precision };
        // LZ_MM: the other setting's box height (default: the tuned one).
        let other_geometry = if v.len() == 6 { Geometry::Slab { lx, ly, lz: Some(v[5] * 1e-3) } } else { rep.geometry };
        let mut solvers = [P3m::new(rep.params, rep.geometry).expect("p3m"), P3m::new(other, other_geometry).expect("p3m")];
        let mut f = vec![[0.0; 3]; pos.len()];
        let mut blocks = [Vec::new(), Vec::new()];
        let ew = Ewald2d::with_tolerance(lx, ly, 1e-12).expect("ewald");
        let mut fref = vec![[0.0; 3]; pos.len()];
        ew.compute(&pos, &q, &mut fref);
        for (s, name) in solvers.iter_mut().zip(["tuned", "other"]) {
            s.compute(&pos, &q, &mut f);
            let diff: Vec<[f64; 3]> = f.iter().zip(&fref).map(|(a, b)| [a[0] - b[0], a[1] - b[1], a[2] - b[2]]).collect();
            println!("ab: {name} measured error {:.3e} (L_z {:.3} mm)", rms(&diff) / rms(&fref), s.lz().unwrap_or(f64::NAN) * 1e3);
        }
        for _ in 0..15 {
            for (s, b) in solvers.iter_mut().zip(blocks.iter_mut()) {
                let t = std::time::Instant::now();
                for _ in 0..200 {
                    s.try_compute_forces(&pos, &q, &mut f).expect("p3m");
                }
                b.push(t.elapsed().as_secs_f64() / 200.0);
            }
        }
        let med = |b: &mut Vec<f64>| {
            b.sort_by(|x, y| x.partial_cmp(y).unwrap());
            b[b.len() / 2]
        };
        let (a, b) = (med(&mut blocks[0]), med(&mut blocks[1]));
        println!("ab: tuned {:?} {:.3} ms, other {:?} (α {:.0}) {:.3} ms, other/tuned {:.3}", rep.params, a * 1e3, other, other.alpha, b * 1e3, b / a);
        return;
    }
    if args.iter().any(|a| a == "profile") {
        // A profile target: 3000 evaluations of the tuned setting, timed in wall-clock and in
        // CPU time of this process (steadier on a shared machine).
        // P3M_SET=ORDER,RC_MM,MX,MY,MZ: profile that setting instead (α scaled as 1/r_c from
        // the tuned α, the tuned box height), with its predicted error.
        let (params, geometry) = match std::env::var("P3M_SET") {
            Ok(v) => {
                let v: Vec<f64> = v.split(',').map(|x| x.parse().expect("a number")).collect();
                assert_eq!(v.len(), 5, "P3M_SET=ORDER,RC_MM,MX,MY,MZ");
                let rc = v[1] * 1e-3;
                let set = P3mParams { alpha: rep.params.alpha * rep.params.r_cut / rc, r_cut: rc, mesh: [v[2] as usize, v[3] as usize, v[4] as usize], order: v[0] as usize, differentiation: rep.params.differentiation, precision: rep.params.precision };
                let f_rms = rms(&{
                    let mut f = vec![[0.0; 3]; pos.len()];
                    P3m::new(rep.params, rep.geometry).expect("p3m").compute(&pos, &q, &mut f);
                    f
                });
                println!(
                    "set: {set:?}, predicted relative error {:.3e} (tuned {:.3e}), model cost {:.3} ms",
                    predicted_error(&set, &pos, &q, &rep.geometry).unwrap() / f_rms,
                    predicted_error(&rep.params, &pos, &q, &rep.geometry).unwrap() / f_rms,
                    estimated_cost(&set, &pos, &q, &rep.geometry).unwrap() * 1e3
                );
                (set, rep.geometry)
            }
            Err(_) => (rep.params, rep.geometry),
        };
        let mut p = P3m::new(params, geometry).expect("p3m");
        // P3M_THREADS=T: the solver on a pool of T threads.
        if let Some(t) = std::env::var("P3M_THREADS").ok().and_then(|v| v.parse::<usize>().ok()) {
            p.set_pool(Some(std::sync::Arc::new(rayon::ThreadPoolBuilder::new().num_threads(t).build().expect("pool"))));
        }
        let mut f = vec![[0.0; 3]; pos.len()];
        p.compute(&pos, &q, &mut f);
        // P3M_FLUSH_KB=K: stream through K KiB of other memory before each evaluation, as
        // the mechanics steps between evaluations of a run do (cold caches).
        let flush_kb: usize = std::env::var("P3M_FLUSH_KB").ok().and_then(|s| s.parse().ok()).unwrap_or(0);
        let mut junk = vec![0.0f64; flush_kb * 128];
        // P3M_REBUILD=1: every evaluation rebuilds the pair list (it is forgotten before each;
        // a rigid shift no longer forces a rebuild, since the list's test discounts a
        // displacement that all charges share).
        let rebuild = std::env::var("P3M_REBUILD").is_ok_and(|v| v == "1");
        let mut flush_time = 0.0;
        let mut stages = [0.0; 4];
        // P3M_EVALS=E: E evaluations instead of 3000 (large tiled beds).
        let evals: usize = std::env::var("P3M_EVALS").ok().and_then(|v| v.parse().ok()).unwrap_or(3000);
        let per_ms = evals as f64 / 1e3;
        let (t, c) = (std::time::Instant::now(), cpu_seconds());
        for _ in 0..evals {
            if rebuild {
                p.forget_pairs();
            }
            if flush_kb > 0 {
                let t0 = std::time::Instant::now();
                for x in junk.iter_mut() {
                    *x += 1.0;
                }
                std::hint::black_box(&junk);
                flush_time += t0.elapsed().as_secs_f64();
            }
            // Forces only, as in a run.
            p.try_compute_forces(&pos, &q, &mut f).expect("p3m");
            let tm = p.timings();
            for (s, x) in stages.iter_mut().zip([tm.real_space, tm.assignment, tm.fft, tm.interpolation]) {
                *s += x;
            }
        }
        let wall = t.elapsed().as_secs_f64() - flush_time;
        let c = c + flush_time;
        println!("profile: {:.3} ms per evaluation (wall), {:.3} ms (CPU, less the flushes' wall time)", wall / per_ms, (cpu_seconds() - c) / per_ms);
        let [r, a, ff, i] = stages.map(|x| x / per_ms);
        println!("  stages [ms]: real space {r:.3}, assignment {a:.3}, fft {ff:.3}, interpolation {i:.3}");
        return;
    }
    let ew = Ewald2d::with_tolerance(lx, ly, 1e-12).expect("ewald");
    let mut fref = vec![[0.0; 3]; pos.len()];
    ew.compute(&pos, &q, &mut fref);
    let f_rms = rms(&fref);
    let run_ad = |mut params: P3mParams, label: &str, ad: bool| {
        params.differentiation = if ad { Differentiation::Analytical } else { Differentiation::Ik };
        let mut p = P3m::new(params, rep.geometry).expect("p3m");
        let (f, t, total) = time(&mut p, &pos, &q, 40);
        let diff: Vec<[f64; 3]> = f.iter().zip(&fref).map(|(a, b)| [a[0] - b[0], a[1] - b[1], a[2] - b[2]]).collect();
        let pred = predicted_error(&params, &pos, &q, &rep.geometry).unwrap() / f_rms;
        let lz = match rep.geometry {
            Geometry::Slab { lz: Some(lz), .. } => lz,
            _ => unreachable!(),
        };
        let q2: f64 = q.iter().map(|x| x * x).sum();
        let tq = std::time::Instant::now();
        let num = chargedem_core::electrostatics::p3m::error::kspace_error_numeric(q2, q.iter().map(|x| x.powi(4)).sum(), q.len(), params.alpha, params.order, params.mesh, [lx, ly, lz], ad);
        let tq = tq.elapsed().as_secs_f64();
        let dh = chargedem_core::electrostatics::p3m::error::kspace_error(q2, q.len(), params.alpha, params.order, params.mesh, [lx, ly, lz]);
        let net = (0..3).map(|d| f.iter().map(|v| v[d]).sum::<f64>()).collect::<Vec<_>>();
        println!("   net force / (N F_rms): {:.2e} {:.2e} {:.2e}", net[0] / (f.len() as f64 * f_rms), net[1] / (f.len() as f64 * f_rms), net[2] / (f.len() as f64 * f_rms));
        println!("   k-space estimate: DH(ik) {:.2e}, numeric({}) {:.2e} ({:.1} ms)", dh / f_rms, if ad { "ad" } else { "ik" }, num / f_rms, tq * 1e3);
        println!(
            "{label:6} p {} rc {:.3} mm α {:.0} mesh {:?}: pred {:.2e} meas {:.2e} | total {:.3} ms = real {:.3} assign {:.3} fft {:.3} interp {:.3}",
            params.order,
            params.r_cut * 1e3,
            params.alpha,
            params.mesh,
            pred,
            rms(&diff) / f_rms,
            total * 1e3,
            t.real_space * 1e3,
            t.assignment * 1e3,
            t.fft * 1e3,
            t.interpolation * 1e3
        );
    };
    let run = |params: P3mParams, label: &str| run_ad(params, label, params.differentiation == Differentiation::Analytical);
    run(rep.params, "tuned");
    if args.iter().any(|a| a == "ad") {
        let tuned_ad = rep.params.differentiation == Differentiation::Analytical;
        run_ad(rep.params, if tuned_ad { "ik" } else { "ad" }, !tuned_ad);
        for mesh in [[20, 20, 48], [24, 24, 48], [18, 18, 48], [24, 24, 54]] {
            for order in [4, 5, 6, 7] {
                let mut pa = rep.params;
                pa.mesh = mesh;
                pa.order = order;
                run_ad(pa, "ik", false);
                run_ad(pa, "ad", true);
            }
        }
    }
    if scan {
        for order in 3..=7 {
            for &scale in &[0.7, 0.85, 1.0, 1.2] {
                let mut params = rep.params;
                params.order = order;
                params.r_cut = rep.params.r_cut * scale;
                params.alpha = rep.params.alpha / scale;
                // Smallest mesh (same aspect) that meets the k-space share of the target.
                let target = predicted_error(&rep.params, &pos, &q, &rep.geometry).unwrap();
                let mut best = None;
                for m0 in 8..64usize {
                    let m0 = chargedem_core::electrostatics::p3m::fft_friendly(m0, false);
                    let h = lx / m0 as f64;
                    let lz = match rep.geometry {
                        Geometry::Slab { lz: Some(lz), .. } => lz,
                        _ => unreachable!(),
                    };
                    params.mesh = [m0, chargedem_core::electrostatics::p3m::fft_friendly((ly / h).ceil() as usize, false), chargedem_core::electrostatics::p3m::fft_friendly((lz / h).ceil() as usize, true)];
                    if predicted_error(&params, &pos, &q, &rep.geometry).unwrap() <= target * 1.05 {
                        best = Some(params);
                        break;
                    }
                }
                if let Some(b) = best {
                    run(b, "scan");
                }
            }
        }
    }
}
