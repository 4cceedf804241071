//! Haff–Werner regularised kinetic (Coulomb) friction.
//!
//! With v_t the tangential velocity of the contact point and F_n the normal force:
//!
//! ```text
//! F_t = −min(γ_t |v_t|, μ F_n) v_t / |v_t|
//! ```
//!
//! Below the crossover speed μF_n/γ_t the force is viscous; above it, Coulomb sliding at μF_n.
//! No static spring and no extra state per contact.
//!
//! Reference: P. K. Haff and B. T. Werner, Powder Technol. 48, 239 (1986),
//! doi:10.1016/0032-5910(86)80044-4; T. Pöschel and T. Schwager, *Computational Granular
//! Dynamics* (Springer 2005), §2.3.
//!
//! Parameters: `mu` μ \[1\]; `gamma_grain`, `gamma_wall` γ_t [kg/s] for grain–grain and grain–wall
//! pairs (default 0.2 m_t/dt with m_t = (2/7) m*, so that sticking relaxes in about 5 steps).

use super::lanes::{Lanes, LANES};
use super::TangentialLaw;

/// Haff–Werner kinetic friction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HaffWerner {
    /// Friction coefficient μ \[1\].
    pub mu: f64,
    /// Tangential damping of grain–grain pairs γ_t [kg/s].
    pub gamma_grain: f64,
    /// Tangential damping of grain–wall pairs γ_t [kg/s].
    pub gamma_wall: f64,
}

impl TangentialLaw for HaffWerner {
    #[inline(always)]
    fn force(&self, v_t: [f64; 3], f_n: f64, _normal: [f64; 3], _xi: &mut [f64; 3], wall_pair: bool, _dt: f64) -> [f64; 3] {
        let speed2 = v_t[0] * v_t[0] + v_t[1] * v_t[1] + v_t[2] * v_t[2];
        if speed2 == 0.0 {
            return [0.0; 3];
        }
        let speed = speed2.sqrt();
        let gamma = if wall_pair { self.gamma_wall } else { self.gamma_grain };
        let magnitude = (gamma * speed).min(self.mu * f_n);
        let s = -magnitude / speed;
        [s * v_t[0], s * v_t[1], s * v_t[2]]
    }

    const SPRING: bool = false;

    /// [`force`](Self::force) on all lanes at once, branch-free (the zero-speed case by a
    /// select), so that the square roots and divisions vectorize; the same bits per lane.
    #[inline(always)]
    fn force_lanes(&self, v_t: &[Lanes; 3], f_n: &Lanes, _normal: &[Lanes; 3], _xi: &mut [[f64; 3]; LANES], wall_pair: &[bool; LANES], _active: &[bool; LANES], _dt: f64) -> [Lanes; 3] {
        let mut out = [[0.0; LANES]; 3];
        for l in 0..LANES {
            let speed2 = v_t[0][l] * v_t[0][l] + v_t[1][l] * v_t[1][l] + v_t[2][l] * v_t[2][l];
            let speed = speed2.sqrt();
            let gamma = if wall_pair[l] { self.gamma_wall } else { self.gamma_grain };
            let magnitude = (gamma * speed).min(self.mu * f_n[l]);
            let s = -magnitude / speed;
            let still = speed2 == 0.0;
            for a in 0..3 {
                out[a][l] = if still { 0.0 } else { s * v_t[a][l] };
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viscous_below_and_coulomb_above_crossover() {
        let hw = HaffWerner { mu: 0.4, gamma_grain: 7.2e-4, gamma_wall: 1.44e-3 };
        let f_n = 1e-6;
        let crossover = 0.4 * f_n / 7.2e-4;
        let mut xi = [0.0; 3];
        let slow = hw.force([0.1 * crossover, 0.0, 0.0], f_n, [0.0, 0.0, 1.0], &mut xi, false, 5e-5);
        assert!((slow[0] + 7.2e-4 * 0.1 * crossover).abs() < 1e-20);
        let fast = hw.force([0.0, 10.0 * crossover, 0.0], f_n, [0.0, 0.0, 1.0], &mut xi, false, 5e-5);
        assert!((fast[1] + 0.4 * f_n).abs() < 1e-20);
        assert_eq!(fast[0], 0.0);
        assert_eq!(hw.force([0.0; 3], f_n, [0.0, 0.0, 1.0], &mut xi, false, 5e-5), [0.0; 3]);
    }
}
