//! Cheap observables of the mechanical state, computed on demand (nothing is computed
//! between samples).

use crate::domain::Domain;
use crate::neighbor::VerletList;
use crate::state::{Kind, ParticleState};

/// Mean speed ⟨|v|⟩ of the free grains [m/s].
pub fn mean_speed(s: &ParticleState) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for i in 0..s.len() {
        if s.kind[i] == Kind::Free {
            let v = s.velocity[i];
            sum += (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            n += 1;
        }
    }
    if n == 0 {
        0.0
    } else {
        sum / n as f64
    }
}

/// Granular temperature of the paper, T = Σ ½ m v_z² over free grains \[J\].
pub fn kinetic_energy_z(s: &ParticleState) -> f64 {
    (0..s.len()).filter(|&i| s.kind[i] == Kind::Free).map(|i| 0.5 * s.mass[i] * s.velocity[i][2] * s.velocity[i][2]).sum()
}

/// Largest overlap δ = R_i + R_j − r over listed pairs \[m\] (0 if none touch).
pub fn max_overlap(s: &ParticleState, list: &VerletList) -> f64 {
    let mut best = 0.0f64;
    for k in 0..list.len() {
        let (i, j) = (list.first()[k] as usize, list.second()[k] as usize);
        let sh = list.shift(k);
        let d = [s.position[i][0] - s.position[j][0] + sh[0], s.position[i][1] - s.position[j][1] + sh[1], s.position[i][2] - s.position[j][2] + sh[2]];
        let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        best = best.max(s.radius[i] + s.radius[j] - r);
    }
    best
}

/// Total force on the grains of each wall, [bottom, top] (2, 3) \[N\].
pub fn wall_forces(s: &ParticleState) -> [[f64; 3]; 2] {
    let mut out = [[0.0; 3]; 2];
    for i in 0..s.len() {
        let w = match s.kind[i] {
            Kind::WallBottom => 0,
            Kind::WallTop => 1,
            Kind::Free => continue,
        };
        for a in 0..3 {
            out[w][a] += s.force[i][a];
        }
    }
    out
}

/// Effective bed height H_eff = z_top − z_bot − 2R̄ between the inner tangent planes \[m\].
pub fn effective_height(domain: &Domain, wall_radius: f64) -> f64 {
    domain.wall_z[1] - domain.wall_z[0] - 2.0 * wall_radius
}
