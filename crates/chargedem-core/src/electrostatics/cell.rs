//! Periodic cell geometry: three cell vectors, fractional coordinates, reciprocal vectors.
//!
//! r = Σ_d s_d a_d (s the fractional coordinates), s_d = b_d · r with b_d · a_e = δ_de,
//! reciprocal lattice k = 2π Σ_d n_d b_d, volume V = a_1 · (a_2 × a_3), perpendicular
//! width along d w_d = 1/|b_d| (the distance between the two faces of the cell that the
//! other two vectors span). General (triclinic) cells are supported; lengths in \[m\].
//!
//! Lees–Edwards cell (physics.md §5): the images of a sheared periodic box form the exact
//! lattice a_1 = (L_x,0,0), a_2 = (0,L_y,0), a_3 = (δ,0,L_z) with δ the image offset. δ and
//! δ + L_x span the same lattice, so [`Cell::lees_edwards`] takes the representative
//! δ ∈ [−L_x/2, L_x/2) ([`lees_edwards_tilt`]): the least skewed cell, whose widths stay
//! ≥ L_z/√(1 + L_x²/4L_z²) and whose mesh stays closest to orthorhombic.

/// A parallelepiped cell given by its three cell vectors a_d (rows of `a`) \[m\].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cell {
    /// Cell vectors a_1, a_2, a_3 (one per row) \[m\].
    pub a: [[f64; 3]; 3],
    /// Dual vectors b_1, b_2, b_3 (one per row) with b_d · a_e = δ_de [1/m].
    pub b: [[f64; 3]; 3],
    /// Volume |a_1 · (a_2 × a_3)| \[m³\].
    pub volume: f64,
}

fn cross(u: [f64; 3], v: [f64; 3]) -> [f64; 3] {
    [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
}

fn dot(u: [f64; 3], v: [f64; 3]) -> f64 {
    u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
}

impl Cell {
    /// Builds the cell from its three vectors (rows) \[m\].
    ///
    /// # Errors
    /// If the vectors are not finite or span a degenerate (zero-volume) cell.
    pub fn new(a: [[f64; 3]; 3]) -> Result<Cell, String> {
        if a.iter().flatten().any(|x| !x.is_finite()) {
            return Err(format!("cell vectors must be finite, got {a:?}"));
        }
        let det = dot(a[0], cross(a[1], a[2]));
        let scale = (dot(a[0], a[0]) * dot(a[1], a[1]) * dot(a[2], a[2])).sqrt();
        if !(det.abs() > 1e-12 * scale) {
            return Err(format!("cell vectors {a:?} are degenerate (volume {det})"));
        }
        let b = [
            cross(a[1], a[2]).map(|x| x / det),
            cross(a[2], a[0]).map(|x| x / det),
            cross(a[0], a[1]).map(|x| x / det),
        ];
        Ok(Cell { a, b, volume: det.abs() })
    }

    /// Orthorhombic cell with side lengths `l` \[m\].
    ///
    /// # Errors
    /// If a length is not finite and positive.
    pub fn orthorhombic(l: [f64; 3]) -> Result<Cell, String> {
        Cell::new([[l[0], 0.0, 0.0], [0.0, l[1], 0.0], [0.0, 0.0, l[2]]])
    }

    /// The Lees–Edwards cell of a sheared periodic box L_x × L_y × L_z \[m\] with image offset
    /// `offset` Δ \[m\] (any real value): a_3 = (δ, 0, L_z) with δ = [`lees_edwards_tilt`]`(Δ, L_x)`.
    ///
    /// # Errors
    /// If a length is not finite and positive or the offset is not finite.
    pub fn lees_edwards(lx: f64, ly: f64, lz: f64, offset: f64) -> Result<Cell, String> {
        if !offset.is_finite() {
            return Err(format!("Lees–Edwards offset must be finite, got {offset}"));
        }
        for (name, v) in [("lx", lx), ("ly", ly), ("lz", lz)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("Lees–Edwards cell: {name} must be finite and positive, got {v}"));
            }
        }
        Cell::new([[lx, 0.0, 0.0], [0.0, ly, 0.0], [lees_edwards_tilt(offset, lx), 0.0, lz]])
    }

    /// Fractional coordinates s_d = b_d · r (not wrapped).
    #[inline]
    pub fn frac(&self, r: [f64; 3]) -> [f64; 3] {
        [dot(self.b[0], r), dot(self.b[1], r), dot(self.b[2], r)]
    }

    /// Cartesian position Σ_d s_d a_d \[m\].
    #[inline]
    pub fn cart(&self, s: [f64; 3]) -> [f64; 3] {
        let mut r = [0.0; 3];
        for d in 0..3 {
            for c in 0..3 {
                r[c] += s[d] * self.a[d][c];
            }
        }
        r
    }

    /// Reciprocal vector 2π Σ_d n_d b_d [1/m] for real-valued indices n.
    #[inline]
    pub fn kvec(&self, n: [f64; 3]) -> [f64; 3] {
        let tp = 2.0 * std::f64::consts::PI;
        let mut k = [0.0; 3];
        for d in 0..3 {
            for c in 0..3 {
                k[c] += tp * n[d] * self.b[d][c];
            }
        }
        k
    }

    /// Perpendicular widths w_d = 1/|b_d| \[m\].
    pub fn widths(&self) -> [f64; 3] {
        [0, 1, 2].map(|d| 1.0 / dot(self.b[d], self.b[d]).sqrt())
    }

    /// Lengths |a_d| \[m\].
    pub fn lengths(&self) -> [f64; 3] {
        [0, 1, 2].map(|d| dot(self.a[d], self.a[d]).sqrt())
    }
}

/// Wraps a fractional coordinate into [0, 1).
#[inline]
pub fn wrap_unit(s: f64) -> f64 {
    let w = s - s.floor();
    if w >= 1.0 {
        0.0
    } else {
        w
    }
}

/// The representative δ ∈ [−L_x/2, L_x/2) \[m\] of the Lees–Edwards offset `offset` \[m\] modulo
/// the period `lx` \[m\] (δ and δ + n L_x span the same lattice).
#[inline]
pub fn lees_edwards_tilt(offset: f64, lx: f64) -> f64 {
    let half = 0.5 * lx;
    let mut t = offset - lx * ((offset + half) / lx).floor();
    // Round-off at the edges of the interval.
    if t >= half {
        t -= lx;
    } else if t < -half {
        t += lx;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tilt_remap_is_in_range_and_lattice_equivalent() {
        let lx = 3.0e-3;
        for &o in &[0.0, 0.2 * lx, 0.5 * lx, 0.4999999 * lx, 0.5000001 * lx, -0.5 * lx, 0.99 * lx, 7.3 * lx, -2.6 * lx] {
            let t = lees_edwards_tilt(o, lx);
            assert!(t >= -0.5 * lx && t < 0.5 * lx, "offset {o}: tilt {t}");
            let n = (o - t) / lx;
            assert!((n - n.round()).abs() < 1e-9, "offset {o}: tilt {t} differs by {n} periods");
        }
        assert_eq!(lees_edwards_tilt(0.5 * lx, lx), -0.5 * lx);
        // The dual vectors of the sheared cell: b_1 · a_3 = 0 needs the z component −δ/(L_x L_z).
        let c = Cell::lees_edwards(lx, 2e-3, 4e-3, 0.3 * lx).unwrap();
        assert!((c.b[0][2] + 0.3 * lx / (lx * 4e-3)).abs() < 1e-9);
        assert!((c.volume - lx * 2e-3 * 4e-3).abs() < 1e-20);
    }
}
