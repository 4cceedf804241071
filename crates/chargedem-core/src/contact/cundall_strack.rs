//! Cundall–Strack tangential spring with a Coulomb limit (static friction), an option.
//!
//! The spring ξ integrates the tangential contact velocity and is kept in the tangent plane:
//!
//! ```text
//! ξ ← ξ − (ξ·n̂) n̂ + v_t dt,     F_t = −k_t ξ,     if |F_t| > μF_n: ξ ← ξ μF_n/|k_t ξ|
//! ```
//!
//! Reference: P. A. Cundall and O. D. L. Strack, Géotechnique 29, 47 (1979),
//! doi:10.1680/geot.1979.29.1.47.
//!
//! Parameters: `mu` μ \[1\]; `k_tangential` k_t [N/m] (default (2/7) k_l).

use super::TangentialLaw;

/// Cundall–Strack tangential spring.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CundallStrack {
    /// Friction coefficient μ \[1\].
    pub mu: f64,
    /// Tangential stiffness k_t [N/m].
    pub k_tangential: f64,
}

impl TangentialLaw for CundallStrack {
    #[inline(always)]
    fn force(&self, v_t: [f64; 3], f_n: f64, n: [f64; 3], xi: &mut [f64; 3], _wall_pair: bool, dt: f64) -> [f64; 3] {
        // Rotating contacts carry the spring with them: project it back into the tangent plane.
        let xn = xi[0] * n[0] + xi[1] * n[1] + xi[2] * n[2];
        for a in 0..3 {
            xi[a] += v_t[a] * dt - xn * n[a];
        }
        let mut f = [-self.k_tangential * xi[0], -self.k_tangential * xi[1], -self.k_tangential * xi[2]];
        let fm2 = f[0] * f[0] + f[1] * f[1] + f[2] * f[2];
        let limit = self.mu * f_n;
        if fm2 > limit * limit {
            let scale = limit / fm2.sqrt();
            for a in 0..3 {
                xi[a] *= scale;
                f[a] *= scale;
            }
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spring_then_slip() {
        let cs = CundallStrack { mu: 0.4, k_tangential: 0.02 };
        let mut xi = [0.0; 3];
        let n = [0.0, 0.0, 1.0];
        let f = cs.force([1e-3, 0.0, 0.0], 1.0, n, &mut xi, false, 1e-3);
        assert!((f[0] + 0.02 * 1e-6).abs() < 1e-20);
        // A large displacement saturates at mu F_n and keeps the spring on the Coulomb cone.
        let f = cs.force([1e3, 0.0, 0.0], 1e-6, n, &mut xi, false, 1e-3);
        assert!((f[0] + 0.4e-6).abs() < 1e-18);
        assert!((0.02 * xi[0] - 0.4e-6).abs() < 1e-18);
        // A normal component of the spring is projected out.
        let mut xi = [0.0, 0.0, 1e-3];
        let f = cs.force([0.0; 3], 1.0, n, &mut xi, false, 1e-3);
        assert_eq!(f[2], 0.0);
    }
}
