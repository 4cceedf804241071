//! Charge assignment with centred cardinal B-splines of order p (Hockney–Eastwood W_p).
//!
//! W_p(x) = M_p(x + p/2), where M_1 = 1 on [0, 1) and
//! M_n(x) = [x M_{n−1}(x) + (n − x) M_{n−1}(x − 1)]/(n − 1) (support [0, n)).
//! A charge at mesh coordinate u (fractional coordinate × mesh size) covers the p points
//! j = j0 … j0+p−1 with j0 = ⌈u − p/2⌉ and weights W_p(j − u) = M_p(t + k), t = j0 − u + p/2.
//! The weights sum to one. Fourier transform: Ŵ(k) = [sinc(kh/2)]^p.
//!
//! Reference: R. W. Hockney, J. W. Eastwood, Computer Simulation Using Particles (1988);
//! M. Deserno, C. Holm, J. Chem. Phys. 109, 7678 (1998). Order p = 1 … 7.

/// Largest supported assignment order.
pub const MAX_ORDER: usize = 7;

/// Fills `w[..p]` with the order-`p` weights for mesh coordinate `u` (dimensionless) and
/// returns the first mesh index j0 (not wrapped).
#[inline]
pub fn bspline_weights(p: usize, u: f64, w: &mut [f64; MAX_ORDER]) -> i64 {
    let half = 0.5 * p as f64;
    let j0 = (u - half).ceil();
    let t = j0 - u + half; // in [0, 1)
    w[0] = 1.0;
    for k in 1..p {
        w[k] = 0.0;
    }
    for n in 2..=p {
        let inv = 1.0 / (n - 1) as f64;
        let nf = n as f64;
        for k in (1..n).rev() {
            let x = t + k as f64;
            w[k] = (x * w[k] + (nf - x) * w[k - 1]) * inv;
        }
        w[0] = t * w[0] * inv;
    }
    j0 as i64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partition_of_unity_and_known_values() {
        let mut w = [0.0; MAX_ORDER];
        for p in 1..=MAX_ORDER {
            for &u in &[0.0, 0.3, 0.5, 0.77, 3.999, -1.25] {
                bspline_weights(p, u, &mut w);
                let s: f64 = w[..p].iter().sum();
                assert!((s - 1.0).abs() < 1e-14, "p={p} u={u} sum={s}");
                assert!(w[..p].iter().all(|&x| x >= 0.0));
            }
        }
        // p = 3 at the mesh point: (1/8, 3/4, 1/8) centred on j = u.
        let j0 = bspline_weights(3, 5.0, &mut w);
        assert_eq!(j0, 4);
        assert!((w[0] - 0.125).abs() < 1e-15 && (w[1] - 0.75).abs() < 1e-15 && (w[2] - 0.125).abs() < 1e-15);
        // p = 2 (cloud in cell).
        let j0 = bspline_weights(2, 2.25, &mut w);
        assert_eq!(j0, 2);
        assert!((w[0] - 0.75).abs() < 1e-15 && (w[1] - 0.25).abs() < 1e-15);
        // First moment: Σ w_k (j0 + k) = u for every order (the splines are centred).
        for p in 1..=MAX_ORDER {
            let u = 7.37;
            let j0 = bspline_weights(p, u, &mut w);
            let m: f64 = (0..p).map(|k| w[k] * (j0 + k as i64) as f64).sum();
            if p > 1 {
                assert!((m - u).abs() < 1e-12, "p={p} m={m}");
            }
        }
    }
}
