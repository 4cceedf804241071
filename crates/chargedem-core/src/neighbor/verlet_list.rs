//! Verlet (neighbor) list with a skin, built from a [`CellGrid`].
//!
//! A pair (i, j), i < j, is listed when |x_i − x_j + s| < R_i + R_j + skin, with s the image
//! shift of the minimum image at build time. The list is valid until some particle has moved by
//! more than skin/2 since the build ([`VerletList::needs_rebuild`]). Wall–wall pairs are never
//! listed: wall grains do not interact with each other.

use super::cell_list::CellGrid;
use crate::domain::Domain;
use crate::error::Result;
use crate::state::Kind;

/// Half neighbor list in pair form (pair k is `(first[k], second[k])` with image `shift[k]`).
#[derive(Debug, Clone)]
pub struct VerletList {
    /// Skin distance added to the contact distance [m].
    pub skin: f64,
    first: Vec<u32>,
    second: Vec<u32>,
    shift: Vec<[f64; 3]>,
    /// Positions at the last build (n, 3) [m].
    pub reference: Vec<[f64; 3]>,
    /// Number of builds so far.
    pub builds: u64,
    grid: CellGrid,
    max_index: usize,
}

impl VerletList {
    /// An empty list with the given skin [m].
    pub fn new(skin: f64) -> Self {
        VerletList { skin, first: Vec::new(), second: Vec::new(), shift: Vec::new(), reference: Vec::new(), builds: 0, grid: CellGrid::new(), max_index: 0 }
    }

    /// First particle index of each pair.
    #[inline]
    pub fn first(&self) -> &[u32] {
        &self.first
    }

    /// Second particle index of each pair (always > first).
    #[inline]
    pub fn second(&self) -> &[u32] {
        &self.second
    }

    /// Image shift [m] to add to x_first − x_second of each pair.
    #[inline]
    pub fn shift(&self) -> &[[f64; 3]] {
        &self.shift
    }

    /// Number of listed pairs.
    pub fn len(&self) -> usize {
        self.first.len()
    }

    /// One past the largest particle index in the list (0 when empty); the list is valid for
    /// particle arrays at least this long.
    pub fn max_index(&self) -> usize {
        self.max_index
    }

    /// Whether no pair is listed.
    pub fn is_empty(&self) -> bool {
        self.first.is_empty()
    }

    /// Build the list from `positions` (n, 3) [m], which must be wrapped into the domain.
    ///
    /// # Errors
    /// When the interaction range reaches half of a period.
    pub fn build(&mut self, positions: &[[f64; 3]], radius: &[f64], kind: &[Kind], domain: &Domain) -> Result<()> {
        let r_max = radius.iter().cloned().fold(0.0, f64::max);
        let cutoff = 2.0 * r_max + self.skin;
        self.grid.build(positions, [Some(domain.lx), Some(domain.ly), domain.lz], cutoff)?;
        self.first.clear();
        self.second.clear();
        self.shift.clear();
        for i in 0..positions.len() {
            let pi = positions[i];
            let ri = radius[i];
            let wi = kind[i].is_wall();
            let first = &mut self.first;
            let second = &mut self.second;
            let shifts = &mut self.shift;
            let skin = self.skin;
            self.grid.for_each_half_candidate(i, |j, s| {
                if j == i || (wi && kind[j].is_wall()) {
                    return;
                }
                let pj = positions[j];
                let d = [pi[0] - pj[0] + s[0], pi[1] - pj[1] + s[1], pi[2] - pj[2] + s[2]];
                let reach = ri + radius[j] + skin;
                if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < reach * reach {
                    // Keep first < second; the image shift changes sign with the order.
                    if i < j {
                        first.push(i as u32);
                        second.push(j as u32);
                        shifts.push(s);
                    } else {
                        first.push(j as u32);
                        second.push(i as u32);
                        shifts.push([-s[0], -s[1], -s[2]]);
                    }
                }
            });
        }
        self.max_index = self.second.iter().map(|&j| j as usize + 1).max().unwrap_or(0);
        self.reference.clear();
        self.reference.extend_from_slice(positions);
        self.builds += 1;
        Ok(())
    }

    /// Whether some particle moved more than skin/2 since the last build.
    pub fn needs_rebuild(&self, positions: &[[f64; 3]]) -> bool {
        if self.reference.len() != positions.len() {
            return true;
        }
        let limit = 0.25 * self.skin * self.skin;
        positions.iter().zip(&self.reference).any(|(p, r)| {
            let d = [p[0] - r[0], p[1] - r[1], p[2] - r[2]];
            d[0] * d[0] + d[1] * d[1] + d[2] * d[2] > limit
        })
    }
}

/// All pairs (i < j, not both walls) with |minimum-image separation| < R_i + R_j + skin, by
/// brute force over all pairs. The oracle for tests of [`VerletList`].
pub fn brute_force_pairs(positions: &[[f64; 3]], radius: &[f64], kind: &[Kind], domain: &Domain, skin: f64) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for i in 0..positions.len() {
        for j in i + 1..positions.len() {
            if kind[i].is_wall() && kind[j].is_wall() {
                continue;
            }
            let mut d = [0.0; 3];
            for a in 0..3 {
                d[a] = positions[i][a] - positions[j][a];
            }
            let s = domain.minimum_image_shift(d);
            let r2: f64 = (0..3).map(|a| (d[a] + s[a]) * (d[a] + s[a])).sum();
            let reach = radius[i] + radius[j] + skin;
            if r2 < reach * reach {
                out.push((i as u32, j as u32));
            }
        }
    }
    out
}
