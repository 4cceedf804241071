//! Walton–Braun hysteretic normal force (linear loading and unloading stiffnesses).
//!
//! With overlap δ = R_i + R_j − |r_ij| > 0 and δ_max the largest overlap of this contact:
//!
//! ```text
//! loading   (δ ≥ δ_max):  F_n = k_l δ,                    then δ_max ← δ
//! unloading (δ < δ_max):  F_n = max(0, k_u (δ − δ_0)),    δ_0 = δ_max (1 − k_l/k_u)
//! ```
//!
//! The force is continuous at δ_max, never attractive, and a binary collision has the
//! speed-independent restitution e = sqrt(k_l/k_u). The state δ_max is dropped when the grains
//! separate (δ ≤ 0). Loading lasts (π/2) sqrt(m*/k_l) and unloading (π/2) sqrt(m*/k_u).
//!
//! Reference: O. R. Walton and R. L. Braun, J. Rheol. 30, 949 (1986), doi:10.1122/1.549893.
//!
//! Parameters: `k_load` k_l [N/m], `k_unload` k_u [N/m] with k_u ≥ k_l > 0.

use crate::error::{Error, Result};

/// Walton–Braun normal force law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaltonBraun {
    /// Loading stiffness k_l [N/m].
    pub k_load: f64,
    /// Unloading stiffness k_u [N/m].
    pub k_unload: f64,
    /// 1 − k_l/k_u, precomputed.
    plastic_fraction: f64,
}

impl WaltonBraun {
    /// A law with loading stiffness `k_load` and unloading stiffness `k_unload` [N/m].
    ///
    /// # Errors
    /// Non-positive stiffness, or k_u < k_l (that would create energy).
    pub fn new(k_load: f64, k_unload: f64) -> Result<Self> {
        if !(k_load.is_finite() && k_load > 0.0) {
            return Err(Error::invalid("contact.k_load", k_load, "must be a finite stiffness > 0 N/m"));
        }
        if !(k_unload.is_finite() && k_unload >= k_load) {
            return Err(Error::invalid(
                "contact.k_unload",
                k_unload,
                &format!("must be finite and >= contact.k_load = {k_load} N/m (restitution sqrt(k_l/k_u) <= 1)"),
            ));
        }
        Ok(WaltonBraun { k_load, k_unload, plastic_fraction: 1.0 - k_load / k_unload })
    }

    /// Normal force magnitude \[N\] at overlap `delta` \[m\] > 0, updating the contact's `delta_max` \[m\].
    #[inline(always)]
    pub fn force(&self, delta: f64, delta_max: &mut f64) -> f64 {
        // Both branches are evaluated and one is selected by a bit mask: whether a contact
        // loads or unloads is unpredictable from pair to pair, a mispredicted branch costs more
        // than the arithmetic, and the compiler turns a plain `if` on a loaded value back into
        // a branch (black_box keeps it from seeing through the mask). The mask selects exact
        // values, so the result is the same bit for bit.
        let old = *delta_max;
        let mask = std::hint::black_box(0u64.wrapping_sub((delta >= old) as u64));
        let pick = |a: f64, b: f64| f64::from_bits((a.to_bits() & mask) | (b.to_bits() & !mask));
        let load = self.k_load * delta;
        let unload = (self.k_unload * (delta - old * self.plastic_fraction)).max(0.0);
        *delta_max = pick(delta, old);
        pick(load, unload)
    }

    /// Restitution coefficient sqrt(k_l/k_u).
    pub fn restitution(&self) -> f64 {
        (self.k_load / self.k_unload).sqrt()
    }

    /// Duration \[s\] of a binary contact with reduced mass `reduced_mass` \[kg\]:
    /// (π/2)(sqrt(m*/k_l) + sqrt(m*/k_u)), the time during which the force is non-zero.
    pub fn contact_time(&self, reduced_mass: f64) -> f64 {
        std::f64::consts::FRAC_PI_2 * ((reduced_mass / self.k_load).sqrt() + (reduced_mass / self.k_unload).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn load_unload_reload_cycle() {
        let wb = WaltonBraun::new(0.07, 0.08).unwrap();
        let mut dmax = 0.0;
        // Load to 1e-5 along k_l.
        for k in 1..=10 {
            let d = k as f64 * 1e-6;
            assert_eq!(wb.force(d, &mut dmax), 0.07 * d);
        }
        assert_eq!(dmax, 10.0 * 1e-6);
        // Partial unload on the k_u line through delta_0 = dmax (1 - k_l/k_u).
        let d0 = dmax * (1.0 - 0.07 / 0.08);
        let f = wb.force(6e-6, &mut dmax);
        assert!((f - 0.08 * (6e-6 - d0)).abs() < 1e-18);
        // Reload retraces the k_u line, then rejoins k_l beyond dmax.
        let f = wb.force(9e-6, &mut dmax);
        assert!((f - 0.08 * (9e-6 - d0)).abs() < 1e-18);
        let f = wb.force(1.2e-5, &mut dmax);
        assert_eq!(f, 0.07 * 1.2e-5);
        assert_eq!(dmax, 1.2e-5);
        // Below delta_0 the force is zero, never attractive.
        let d0 = 1.2e-5 * (1.0 - 0.07 / 0.08);
        assert_eq!(wb.force(0.5 * d0, &mut dmax), 0.0);
        // Continuity at dmax from the unloading side.
        let f_below = wb.force(1.2e-5 * (1.0 - 1e-12), &mut dmax);
        assert!((f_below - 0.07 * 1.2e-5).abs() < 1e-15);
    }

    #[test]
    fn rejects_bad_stiffness() {
        assert!(WaltonBraun::new(-0.07, 0.08).unwrap_err().to_string().contains("contact.k_load = -0.07"));
        assert!(WaltonBraun::new(0.08, 0.07).unwrap_err().to_string().contains("contact.k_unload"));
    }
}
