//! The simulation domain: a box periodic in x and y, and in z either bounded by two walls of
//! embedded grains or periodic (used for tests of conservation laws).
//!
//! Lengths [m], velocities [m/s]. Periodic coordinates are wrapped lazily (only when the
//! neighbor list is rebuilt), so between rebuilds a coordinate may lie slightly outside [0, L).

use crate::error::{Error, Result};

/// Index of the bottom wall in per-wall arrays.
pub const BOTTOM: usize = 0;
/// Index of the top wall in per-wall arrays.
pub const TOP: usize = 1;

/// Box geometry and wall motion.
#[derive(Debug, Clone, PartialEq)]
pub struct Domain {
    /// Periodic length along x [m].
    pub lx: f64,
    /// Periodic length along y [m].
    pub ly: f64,
    /// Periodic length along z [m] if z is periodic; `None` when walls bound z.
    pub lz: Option<f64>,
    /// Height of the centre plane of each wall's grains, [bottom, top] [m].
    pub wall_z: [f64; 2],
    /// Prescribed velocity of each wall, [bottom, top] (n=2, 3) [m/s].
    pub wall_velocity: [[f64; 3]; 2],
}

impl Domain {
    /// A box periodic in x and y with walls at `wall_z` (bottom, top).
    ///
    /// # Errors
    /// Non-positive lengths or walls out of order.
    pub fn slab(lx: f64, ly: f64, wall_z: [f64; 2]) -> Result<Self> {
        check_length("domain.lx", lx)?;
        check_length("domain.ly", ly)?;
        if !(wall_z[1] > wall_z[0]) {
            return Err(Error::invalid("domain.wall_z", format!("{:?}", wall_z), "top wall must lie above the bottom wall"));
        }
        Ok(Domain { lx, ly, lz: None, wall_z, wall_velocity: [[0.0; 3]; 2] })
    }

    /// A fully periodic box.
    ///
    /// # Errors
    /// Non-positive lengths.
    pub fn periodic(lx: f64, ly: f64, lz: f64) -> Result<Self> {
        check_length("domain.lx", lx)?;
        check_length("domain.ly", ly)?;
        check_length("domain.lz", lz)?;
        Ok(Domain { lx, ly, lz: Some(lz), wall_z: [0.0, lz], wall_velocity: [[0.0; 3]; 2] })
    }

    /// Area of the periodic cross-section A = L_x L_y [m²].
    pub fn area(&self) -> f64 {
        self.lx * self.ly
    }

    /// Wrap a position into the primary cell along the periodic axes.
    #[inline]
    pub fn wrap(&self, p: &mut [f64; 3]) {
        p[0] = wrap_coordinate(p[0], self.lx);
        p[1] = wrap_coordinate(p[1], self.ly);
        if let Some(lz) = self.lz {
            p[2] = wrap_coordinate(p[2], lz);
        }
    }

    /// The periodic image shift that brings `d = a - b` to its minimum image (add it to `d`).
    #[inline]
    pub fn minimum_image_shift(&self, d: [f64; 3]) -> [f64; 3] {
        let sz = match self.lz {
            Some(lz) => -lz * (d[2] / lz).round(),
            None => 0.0,
        };
        [-self.lx * (d[0] / self.lx).round(), -self.ly * (d[1] / self.ly).round(), sz]
    }

    /// Whether z is periodic.
    pub fn z_periodic(&self) -> bool {
        self.lz.is_some()
    }
}

/// Wrap `x` into [0, l).
#[inline]
pub fn wrap_coordinate(x: f64, l: f64) -> f64 {
    let w = x - l * (x / l).floor();
    // floor can leave w == l through rounding for tiny negative x.
    if w >= l {
        0.0
    } else {
        w
    }
}

fn check_length(name: &str, v: f64) -> Result<()> {
    if !(v.is_finite() && v > 0.0) {
        return Err(Error::invalid(name, v, "must be a finite length > 0 m"));
    }
    Ok(())
}
