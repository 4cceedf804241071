//! The simulation domain: a box periodic in x and y, and in z either bounded by two walls of
//! embedded grains or periodic (used for tests of conservation laws).
//!
//! Lengths \[m\], velocities [m/s]. Periodic coordinates are wrapped lazily (only when the
//! neighbor list is rebuilt), so between rebuilds a coordinate may lie slightly outside [0, L).
//!
//! Lees–Edwards (physics.md §5). A periodic-z box may carry a [`LeesEdwards`] shear: the image
//! cells above and below are displaced along x by the offset Δ(t), which grows at γ̇ L_z, so the
//! lattice of images is spanned by (L_x,0,0), (0,L_y,0) and a3 = (Δ,0,L_z), and the image of a
//! grain shifted by n a3 moves with velocity v + n γ̇ L_z x̂. Like the coordinates, Δ is wrapped
//! into [0, L_x) only at a neighbor-list rebuild ([`Domain::wrap_lees_edwards`]), so between
//! rebuilds it grows continuously and the image shifts of the listed pairs stay continuous.

use crate::error::{Error, Result};

/// Index of the bottom wall in per-wall arrays.
pub const BOTTOM: usize = 0;
/// Index of the top wall in per-wall arrays.
pub const TOP: usize = 1;

/// Box geometry and wall motion.
#[derive(Debug, Clone, PartialEq)]
pub struct Domain {
    /// Periodic length along x \[m\].
    pub lx: f64,
    /// Periodic length along y \[m\].
    pub ly: f64,
    /// Periodic length along z \[m\] if z is periodic; `None` when walls bound z.
    pub lz: Option<f64>,
    /// Height of the centre plane of each wall's grains, [bottom, top] \[m\].
    pub wall_z: [f64; 2],
    /// Prescribed velocity of each wall, [bottom, top] (n=2, 3) [m/s].
    pub wall_velocity: [[f64; 3]; 2],
    /// Lees–Edwards shear of the periodic z images (requires periodic z); `None` for none.
    pub lees_edwards: Option<LeesEdwards>,
}

/// Lees–Edwards shear: the images at z ± L_z are offset along x by ±Δ and move at ±γ̇ L_z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeesEdwards {
    /// Shear rate γ̇ [1/s] (the mean flow is u_x = γ̇ (z − L_z/2)).
    pub rate: f64,
    /// Current image offset Δ \[m\]; in [0, L_x) right after a neighbor-list rebuild, advanced
    /// continuously by γ̇ L_z dt in between.
    pub offset: f64,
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
        Ok(Domain { lx, ly, lz: None, wall_z, wall_velocity: [[0.0; 3]; 2], lees_edwards: None })
    }

    /// A fully periodic box.
    ///
    /// # Errors
    /// Non-positive lengths.
    pub fn periodic(lx: f64, ly: f64, lz: f64) -> Result<Self> {
        check_length("domain.lx", lx)?;
        check_length("domain.ly", ly)?;
        check_length("domain.lz", lz)?;
        Ok(Domain { lx, ly, lz: Some(lz), wall_z: [0.0, lz], wall_velocity: [[0.0; 3]; 2], lees_edwards: None })
    }

    /// A fully periodic box with Lees–Edwards images: shear rate `rate` γ̇ [1/s] and initial
    /// offset `offset` Δ \[m\] (wrapped into [0, L_x)).
    ///
    /// # Errors
    /// Non-positive lengths, or a non-finite rate or offset.
    pub fn lees_edwards(lx: f64, ly: f64, lz: f64, rate: f64, offset: f64) -> Result<Self> {
        let mut d = Self::periodic(lx, ly, lz)?;
        if !rate.is_finite() {
            return Err(Error::invalid("domain.lees_edwards.rate", rate, "must be a finite shear rate [1/s]"));
        }
        if !offset.is_finite() {
            return Err(Error::invalid("domain.lees_edwards.offset", offset, "must be a finite length [m]"));
        }
        d.lees_edwards = Some(LeesEdwards { rate, offset: wrap_coordinate(offset, lx) });
        Ok(d)
    }

    /// Speed [m/s] of the image one period above relative to the primary cell, γ̇ L_z (0 without
    /// Lees–Edwards).
    #[inline]
    pub fn image_velocity(&self) -> f64 {
        match (self.lees_edwards, self.lz) {
            (Some(le), Some(lz)) => le.rate * lz,
            _ => 0.0,
        }
    }

    /// Current Lees–Edwards offset Δ \[m\] (0 without Lees–Edwards).
    #[inline]
    pub fn shear_offset(&self) -> f64 {
        self.lees_edwards.map_or(0.0, |le| le.offset)
    }

    /// Advance the Lees–Edwards offset by γ̇ L_z dt (no wrapping; a no-op without shear).
    #[inline]
    pub fn advance_shear(&mut self, dt: f64) {
        if let (Some(le), Some(lz)) = (&mut self.lees_edwards, self.lz) {
            le.offset += dt * le.rate * lz;
        }
    }

    /// Wrap the Lees–Edwards offset into [0, L_x) and then `positions` and `velocities` into the
    /// primary cell: a grain with z outside [0, L_z) is moved by −n a3 = (−nΔ, 0, −nL_z) with
    /// n = ⌊z/L_z⌋ and gets v_x −= n γ̇ L_z; x and y are then wrapped as usual. Without
    /// Lees–Edwards this is [`Domain::wrap`] on every position.
    pub fn wrap_lees_edwards(&mut self, positions: &mut [[f64; 3]], velocities: &mut [[f64; 3]]) {
        let (le, lz) = match (&mut self.lees_edwards, self.lz) {
            (Some(le), Some(lz)) => (le, lz),
            _ => {
                for p in positions.iter_mut() {
                    self.wrap(p);
                }
                return;
            }
        };
        le.offset = wrap_coordinate(le.offset, self.lx);
        let (delta, u) = (le.offset, le.rate * lz);
        for (p, v) in positions.iter_mut().zip(velocities.iter_mut()) {
            let n = (p[2] / lz).floor();
            if n != 0.0 {
                p[2] -= n * lz;
                if p[2] >= lz || p[2] < 0.0 {
                    p[2] = wrap_coordinate(p[2], lz);
                }
                p[0] -= n * delta;
                v[0] -= n * u;
            }
            p[0] = wrap_coordinate(p[0], self.lx);
            p[1] = wrap_coordinate(p[1], self.ly);
        }
    }

    /// Area of the periodic cross-section A = L_x L_y \[m²\].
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

    /// Lees–Edwards minimum image of `d = a − b` \[m\]: returns (shift, n) with n = round(d_z/L_z)
    /// the z image, such that `d + shift` is the separation to the nearest image of b, found
    /// by removing n a3 = (nΔ, 0, nL_z) and then the x and y lattice images. Without
    /// Lees–Edwards n is the ordinary z image and the shift is [`Domain::minimum_image_shift`].
    #[inline]
    pub fn lees_edwards_image(&self, d: [f64; 3]) -> ([f64; 3], i32) {
        let (lz, delta) = match self.lz {
            Some(lz) => (lz, self.shear_offset()),
            None => return (self.minimum_image_shift(d), 0),
        };
        let n = (d[2] / lz).round();
        let dx = d[0] - n * delta;
        let sx = -n * delta - self.lx * (dx / self.lx).round();
        let sy = -self.ly * (d[1] / self.ly).round();
        ([sx, sy, -n * lz], n as i32)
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
