//! Periodic cell geometry: three cell vectors, fractional coordinates, reciprocal vectors.
//!
//! r = Σ_d s_d a_d (s the fractional coordinates), s_d = b_d · r with b_d · a_e = δ_de,
//! reciprocal lattice k = 2π Σ_d n_d b_d, volume V = a_1 · (a_2 × a_3), perpendicular
//! width along d w_d = 1/|b_d| (the distance between the two faces of the cell that the
//! other two vectors span). General (triclinic) cells are supported; lengths in [m].

/// A parallelepiped cell given by its three cell vectors a_d (rows of `a`) [m].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cell {
    /// Cell vectors a_1, a_2, a_3 (one per row) [m].
    pub a: [[f64; 3]; 3],
    /// Dual vectors b_1, b_2, b_3 (one per row) with b_d · a_e = δ_de [1/m].
    pub b: [[f64; 3]; 3],
    /// Volume |a_1 · (a_2 × a_3)| [m³].
    pub volume: f64,
}

fn cross(u: [f64; 3], v: [f64; 3]) -> [f64; 3] {
    [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
}

fn dot(u: [f64; 3], v: [f64; 3]) -> f64 {
    u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
}

impl Cell {
    /// Builds the cell from its three vectors (rows) [m].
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

    /// Orthorhombic cell with side lengths `l` [m].
    ///
    /// # Errors
    /// If a length is not finite and positive.
    pub fn orthorhombic(l: [f64; 3]) -> Result<Cell, String> {
        Cell::new([[l[0], 0.0, 0.0], [0.0, l[1], 0.0], [0.0, 0.0, l[2]]])
    }

    /// Fractional coordinates s_d = b_d · r (not wrapped).
    #[inline]
    pub fn frac(&self, r: [f64; 3]) -> [f64; 3] {
        [dot(self.b[0], r), dot(self.b[1], r), dot(self.b[2], r)]
    }

    /// Cartesian position Σ_d s_d a_d [m].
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

    /// Perpendicular widths w_d = 1/|b_d| [m].
    pub fn widths(&self) -> [f64; 3] {
        [0, 1, 2].map(|d| 1.0 / dot(self.b[d], self.b[d]).sqrt())
    }

    /// Lengths |a_d| [m].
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
