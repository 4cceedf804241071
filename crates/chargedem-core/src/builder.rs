//! Initial configurations: the sheared bed of the study (free grains between two walls of
//! embedded grains) by random sequential insertion.
//!
//! Radii R_i ~ N(R̄, (s R̄)²) truncated at ±3σ; all free grains have the same mass
//! m = (4/3)π R̄³ ρ (mechanically identical grains, as in the paper) and I_i = (2/5) m R_i².
//! Wall grains of radius R̄ sit on a square grid (spacing L_x/n_x, L_y/n_y) in two planes.
//! The effective height between the inner tangent planes of the wall-grain layers is
//! H_eff = z_top − z_bot − 2R̄, and the solid fraction is φ = Σ V_i/(A H_eff).
//!
//! Two-dimensional beds (disks, `dimension = 2`) lie in the x–z plane y = L_y/2, so that z is
//! the gap direction in both cases and the same engine, walls and observables serve both: the
//! walls are rows of wall disks along x, the disks have I_i = (1/2) m R_i² and the area
//! fraction is φ = Σ π R_i² / (L_x H_eff). Forces and velocities stay in the plane exactly
//! (every separation has a zero y component). L_y is then only the out-of-plane period of
//! the cell grid and has no physical meaning.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::domain::Domain;
use crate::error::{Error, Result};
use crate::state::{Kind, ParticleState};

/// Parameters of a walled bed.
#[derive(Debug, Clone, PartialEq)]
pub struct BedParams {
    /// Number of free grains.
    pub n_free: usize,
    /// Mean radius R̄ \[m\].
    pub radius_mean: f64,
    /// Relative standard deviation of the radii \[1\].
    pub radius_rel_sd: f64,
    /// Grain density ρ [kg/m³].
    pub density: f64,
    /// Box length along x \[m\].
    pub lx: f64,
    /// Box length along y \[m\].
    pub ly: f64,
    /// Wall grains per wall along x.
    pub wall_nx: usize,
    /// Wall grains per wall along y.
    pub wall_ny: usize,
    /// Solid fraction at insertion \[1\] (physics.md §6.1: 0.25).
    pub phi_insert: f64,
    /// 3 for spheres in a box, 2 for disks in the x–z plane.
    pub dimension: u8,
}

/// Grain mass m = (4/3)π R̄³ ρ \[kg\].
pub fn grain_mass(radius_mean: f64, density: f64) -> f64 {
    4.0 / 3.0 * std::f64::consts::PI * radius_mean.powi(3) * density
}

/// Draw `n` radii from N(R̄, (s R̄)²) truncated at ±3σ by rejection.
pub fn draw_radii(rng: &mut ChaCha8Rng, n: usize, mean: f64, rel_sd: f64) -> Vec<f64> {
    if rel_sd == 0.0 {
        return vec![mean; n];
    }
    let sd = rel_sd * mean;
    let normal = Normal::new(mean, sd).expect("finite sd");
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let r: f64 = normal.sample(rng);
        if (r - mean).abs() <= 3.0 * sd {
            out.push(r);
        }
    }
    out
}

/// Height H_eff \[m\] between the inner tangent planes of the walls that gives solid fraction
/// `phi` for grains of the given radii in cross-section `area` \[m²\].
pub fn height_for_phi(radius: &[f64], area: f64, phi: f64) -> f64 {
    let volume: f64 = radius.iter().map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)).sum();
    volume / (phi * area)
}

/// Height H_eff \[m\] between the inner tangent lines of the walls that gives area fraction
/// `phi` for disks of the given radii in a strip of length `lx` \[m\].
pub fn height_for_area_fraction(radius: &[f64], lx: f64, phi: f64) -> f64 {
    let area: f64 = radius.iter().map(|r| std::f64::consts::PI * r * r).sum();
    area / (phi * lx)
}

/// Build the walled bed: free grains (ids 0..n_free) inserted at random without overlap,
/// then the bottom and top wall grains. Deterministic for a given `seed`.
///
/// # Errors
/// Invalid parameters, or insertion that fails to place every grain.
pub fn build_walled_bed(p: &BedParams, seed: u64) -> Result<(ParticleState, Domain)> {
    check(p)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let rbar = p.radius_mean;
    let radii = draw_radii(&mut rng, p.n_free, rbar, p.radius_rel_sd);
    let mass = grain_mass(rbar, p.density);
    let r_max = radii.iter().cloned().fold(rbar, f64::max);
    // A few grains at low phi would give a gap thinner than a grain: keep room for one layer.
    let planar = p.dimension == 2;
    let h_phi = if planar { height_for_area_fraction(&radii, p.lx, p.phi_insert) } else { height_for_phi(&radii, p.lx * p.ly, p.phi_insert) };
    let h0 = h_phi.max(3.0 * r_max);
    let z_bot = rbar;
    let z_top = z_bot + h0 + 2.0 * rbar;
    let domain = Domain::slab(p.lx, p.ly, [z_bot, z_top])?;
    let plane_y = 0.5 * p.ly;
    let wall_ny = if planar { 1 } else { p.wall_ny };

    let mut walls: Vec<[f64; 3]> = Vec::with_capacity(2 * p.wall_nx * wall_ny);
    for &z in &[z_bot, z_top] {
        for ix in 0..p.wall_nx {
            for iy in 0..wall_ny {
                let y = if planar { plane_y } else { (iy as f64 + 0.5) * p.ly / p.wall_ny as f64 };
                walls.push([(ix as f64 + 0.5) * p.lx / p.wall_nx as f64, y, z]);
            }
        }
    }

    // Random sequential insertion on a coarse grid of buckets for the overlap checks.
    let bucket = 2.0 * r_max;
    let nb = [((p.lx / bucket).floor() as usize).max(1), ((p.ly / bucket).floor() as usize).max(1), (((z_top - z_bot) / bucket).ceil() as usize + 3).max(1)];
    let mut buckets: Vec<Vec<usize>> = vec![Vec::new(); nb[0] * nb[1] * nb[2]];
    let mut pos: Vec<[f64; 3]> = Vec::with_capacity(p.n_free + walls.len());
    let mut rad: Vec<f64> = Vec::with_capacity(p.n_free + walls.len());
    let bucket_of = |x: &[f64; 3]| -> [usize; 3] {
        [
            ((x[0] / p.lx * nb[0] as f64) as usize).min(nb[0] - 1),
            ((x[1] / p.ly * nb[1] as f64) as usize).min(nb[1] - 1),
            ((((x[2] - z_bot) / bucket).floor() + 1.0).max(0.0) as usize).min(nb[2] - 1),
        ]
    };
    let flat = |b: [usize; 3]| (b[0] * nb[1] + b[1]) * nb[2] + b[2];
    for w in &walls {
        let k = pos.len();
        pos.push(*w);
        rad.push(rbar);
        buckets[flat(bucket_of(w))].push(k);
    }
    let max_attempts = 2000 * p.n_free.max(1);
    let mut attempts = 0usize;
    let mut free_pos = Vec::with_capacity(p.n_free);
    for &r in &radii {
        loop {
            attempts += 1;
            if attempts > max_attempts {
                return Err(Error::Setup(format!(
                    "random insertion placed only {} of {} grains after {} attempts at solid fraction {}",
                    free_pos.len(),
                    p.n_free,
                    max_attempts,
                    p.phi_insert
                )));
            }
            let zlo = z_bot + rbar + r;
            let zhi = z_top - rbar - r;
            let (u, v, w) = (rng.gen::<f64>(), rng.gen::<f64>(), rng.gen::<f64>());
            let x = [u * p.lx, if planar { plane_y } else { v * p.ly }, zlo + w * (zhi - zlo)];
            let b = bucket_of(&x);
            let mut ok = true;
            'search: for dx in -1i64..=1 {
                for dy in -1i64..=1 {
                    for dz in -1i64..=1 {
                        let bz = b[2] as i64 + dz;
                        if bz < 0 || bz >= nb[2] as i64 {
                            continue;
                        }
                        let bx = (b[0] as i64 + dx).rem_euclid(nb[0] as i64) as usize;
                        let by = (b[1] as i64 + dy).rem_euclid(nb[1] as i64) as usize;
                        for &k in &buckets[flat([bx, by, bz as usize])] {
                            let mut d = [x[0] - pos[k][0], x[1] - pos[k][1], x[2] - pos[k][2]];
                            d[0] -= p.lx * (d[0] / p.lx).round();
                            d[1] -= p.ly * (d[1] / p.ly).round();
                            let reach = r + rad[k];
                            if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < reach * reach {
                                ok = false;
                                break 'search;
                            }
                        }
                    }
                }
            }
            if ok {
                let k = pos.len();
                pos.push(x);
                rad.push(r);
                buckets[flat(b)].push(k);
                free_pos.push(x);
                break;
            }
        }
    }

    let moment_factor = if planar { 0.5 } else { 0.4 };
    let mut state = ParticleState::default();
    for (i, (x, r)) in free_pos.iter().zip(&radii).enumerate() {
        state.push(i as u32, Kind::Free, *x, [0.0; 3], *r, mass, moment_factor);
    }
    let per_wall = p.wall_nx * wall_ny;
    for (k, w) in walls.iter().enumerate() {
        let kind = if k < per_wall { Kind::WallBottom } else { Kind::WallTop };
        state.push((p.n_free + k) as u32, kind, *w, [0.0; 3], rbar, mass, moment_factor);
    }
    Ok((state, domain))
}

fn check(p: &BedParams) -> Result<()> {
    if p.n_free == 0 {
        return Err(Error::invalid("particles.n", 0, "must be at least 1"));
    }
    let pos = |name: &str, v: f64, unit: &str| -> Result<()> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(Error::invalid(name, v, &format!("must be finite and > 0 {unit}")))
        }
    };
    pos("particles.radius_mean", p.radius_mean, "m")?;
    pos("particles.density", p.density, "kg/m^3")?;
    pos("domain.lx", p.lx, "m")?;
    pos("domain.ly", p.ly, "m")?;
    if !(p.radius_rel_sd.is_finite() && (0.0..0.3).contains(&p.radius_rel_sd)) {
        return Err(Error::invalid("particles.radius_rel_sd", p.radius_rel_sd, "must lie in [0, 0.3)"));
    }
    if p.dimension != 2 && p.dimension != 3 {
        return Err(Error::invalid("dimension", p.dimension, "must be 2 (disks) or 3 (spheres)"));
    }
    if p.wall_nx == 0 || p.wall_ny == 0 {
        return Err(Error::invalid("walls.grid", format!("{}x{}", p.wall_nx, p.wall_ny), "needs at least 1x1 wall grains"));
    }
    if !(p.phi_insert > 0.0 && p.phi_insert < 0.35) {
        return Err(Error::invalid("preparation.phi_insert", p.phi_insert, "must lie in (0, 0.35) for random insertion"));
    }
    Ok(())
}
