//! A uniform cell grid over the particles, periodic along chosen axes.
//!
//! Cells have an edge of at least the requested cutoff, so every pair closer than the cutoff
//! lies in the same or an adjacent cell (27-cell stencil). Along a periodic axis with fewer
//! than three cells the stencil visits the same cell through different images; the pair is
//! still found exactly once provided the cutoff is below half the period, which
//! [`CellGrid::build`] checks.

use crate::error::{Error, Result};

/// Cell grid with CSR storage (allocation reused between builds).
#[derive(Debug, Clone, Default)]
pub struct CellGrid {
    n: [usize; 3],
    origin: [f64; 3],
    inv_size: [f64; 3],
    period: [Option<f64>; 3],
    cell_start: Vec<u32>,
    cell_particles: Vec<u32>,
    particle_cell: Vec<[usize; 3]>,
    /// Position of each particle in `cell_particles`.
    particle_slot: Vec<u32>,
    counts: Vec<u32>,
}

/// A run of consecutive slots `start..end` of [`CellGrid::particles_by_cell`] whose particles
/// share the image `shift` \[m\] (see [`CellGrid::half_runs`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotRun {
    /// First slot.
    pub start: usize,
    /// One past the last slot.
    pub end: usize,
    /// Image shift \[m\]: the candidate separation is x_i − x_j + shift.
    pub shift: [f64; 3],
}

impl CellGrid {
    /// An empty grid.
    pub fn new() -> Self {
        Self::default()
    }

    /// Bin `positions` (n, 3) \[m\] into cells of edge ≥ `cutoff` \[m\].
    ///
    /// `period[d]` is the period \[m\] of axis d, or `None` for an open axis (the grid then spans
    /// the particles' extent). Coordinates on periodic axes must lie in [0, period).
    ///
    /// # Errors
    /// A cutoff that is not positive or not below half of a period.
    pub fn build(&mut self, positions: &[[f64; 3]], period: [Option<f64>; 3], cutoff: f64) -> Result<()> {
        if !(cutoff.is_finite() && cutoff > 0.0) {
            return Err(Error::invalid("neighbor cutoff", cutoff, "must be a finite length > 0 m"));
        }
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in positions {
            for d in 0..3 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        for d in 0..3 {
            match period[d] {
                Some(l) => {
                    if cutoff >= 0.5 * l {
                        return Err(Error::invalid(
                            "neighbor cutoff",
                            format!("{cutoff:.6e} m"),
                            &format!("must be below half the period {:.6e} m of axis {d}", l),
                        ));
                    }
                    self.n[d] = ((l / cutoff).floor() as usize).max(1);
                    self.origin[d] = 0.0;
                    self.inv_size[d] = self.n[d] as f64 / l;
                }
                None => {
                    let extent = if positions.is_empty() { 0.0 } else { hi[d] - lo[d] };
                    self.n[d] = ((extent / cutoff).floor() as usize).clamp(1, 1 << 16);
                    self.origin[d] = if positions.is_empty() { 0.0 } else { lo[d] };
                    self.inv_size[d] = if extent > 0.0 { self.n[d] as f64 / extent } else { 0.0 };
                }
            }
        }
        self.period = period;
        let n_cells = self.n[0] * self.n[1] * self.n[2];
        self.counts.clear();
        self.counts.resize(n_cells, 0);
        self.particle_cell.clear();
        for p in positions {
            let mut c = [0usize; 3];
            for d in 0..3 {
                let f = ((p[d] - self.origin[d]) * self.inv_size[d]).floor();
                c[d] = if f < 0.0 { 0 } else { (f as usize).min(self.n[d] - 1) };
            }
            let f = self.flat(c);
            self.counts[f] += 1;
            self.particle_cell.push(c);
        }
        self.cell_start.clear();
        self.cell_start.reserve(n_cells + 1);
        let mut acc = 0u32;
        self.cell_start.push(0);
        for c in 0..n_cells {
            acc += self.counts[c];
            self.cell_start.push(acc);
        }
        // Fill in particle order so that each cell lists its particles by increasing index.
        self.cell_particles.clear();
        self.cell_particles.resize(positions.len(), 0);
        self.particle_slot.clear();
        self.particle_slot.resize(positions.len(), 0);
        for c in 0..n_cells {
            self.counts[c] = self.cell_start[c];
        }
        for (i, c) in self.particle_cell.iter().enumerate() {
            let f = self.n[1] * self.n[2] * c[0] + self.n[2] * c[1] + c[2];
            self.cell_particles[self.counts[f] as usize] = i as u32;
            self.particle_slot[i] = self.counts[f];
            self.counts[f] += 1;
        }
        Ok(())
    }

    #[inline]
    fn flat(&self, c: [usize; 3]) -> usize {
        self.n[1] * self.n[2] * c[0] + self.n[2] * c[1] + c[2]
    }

    /// The particles cell by cell (cells in the order x, y, z with z fastest; each cell's
    /// particles by increasing index): a permutation of 0..n that puts spatial neighbours
    /// close in memory.
    pub fn particles_by_cell(&self) -> &[u32] {
        &self.cell_particles
    }

    /// Number of cells along each axis.
    pub fn shape(&self) -> [usize; 3] {
        self.n
    }

    /// Call `f(j, shift)` for every particle `j` in the 27 cells around particle `i`'s cell,
    /// where `shift` \[m\] is the image offset such that `d = x_i − x_j + shift` is the candidate
    /// separation vector. Includes `i` itself (with zero shift) and may visit a particle more
    /// than once through distinct images on short periodic axes.
    #[inline]
    pub fn for_each_candidate<F: FnMut(usize, [f64; 3])>(&self, i: usize, mut f: F) {
        let c = self.particle_cell[i];
        let mut cell = [0usize; 3];
        let mut shift = [0.0f64; 3];
        for ox in -1i64..=1 {
            if !self.axis_cell(0, c[0], ox, &mut cell, &mut shift) {
                continue;
            }
            for oy in -1i64..=1 {
                if !self.axis_cell(1, c[1], oy, &mut cell, &mut shift) {
                    continue;
                }
                for oz in -1i64..=1 {
                    if !self.axis_cell(2, c[2], oz, &mut cell, &mut shift) {
                        continue;
                    }
                    let fl = self.flat(cell);
                    let (a, b) = (self.cell_start[fl] as usize, self.cell_start[fl + 1] as usize);
                    for &j in &self.cell_particles[a..b] {
                        f(j as usize, shift);
                    }
                }
            }
        }
    }

    /// The candidates of particle `i` for building pair lists, a cell at a time: `f(js, shift,
    /// own)` for i's own cell (`own`: only its particles after `i` are candidates) and then for
    /// every cell of the 13 of the forward half of the stencil (offsets lexicographically after
    /// (0,0,0)), `js` the cell's particles. Called for every `i`, this visits each unordered
    /// candidate pair once: half the work of [`for_each_candidate`](Self::for_each_candidate).
    /// A caller's loop over `js` can be branch-free.
    #[inline]
    pub fn for_each_half_run<F: FnMut(&[u32], [f64; 3], bool)>(&self, i: usize, mut f: F) {
        let c = self.particle_cell[i];
        let own = self.flat(c);
        let (a, b) = (self.cell_start[own] as usize, self.cell_start[own + 1] as usize);
        f(&self.cell_particles[a..b], [0.0; 3], true);
        self.for_each_forward_cell(c, |fl, shift| {
            let (a, b) = (self.cell_start[fl] as usize, self.cell_start[fl + 1] as usize);
            f(&self.cell_particles[a..b], shift, false);
        });
    }

    /// `f(cell, shift)` for each of the 13 cells of the forward half of the stencil of cell `c`
    /// (offsets lexicographically after (0,0,0), in that order; `cell` flat).
    #[inline(always)]
    fn for_each_forward_cell(&self, c: [usize; 3], mut f: impl FnMut(usize, [f64; 3])) {
        let mut cell = [0usize; 3];
        let mut shift = [0.0f64; 3];
        for ox in 0i64..=1 {
            if !self.axis_cell(0, c[0], ox, &mut cell, &mut shift) {
                continue;
            }
            for oy in -1i64..=1 {
                if ox == 0 && oy < 0 {
                    continue;
                }
                if !self.axis_cell(1, c[1], oy, &mut cell, &mut shift) {
                    continue;
                }
                for oz in -1i64..=1 {
                    if ox == 0 && oy == 0 && oz <= 0 {
                        continue;
                    }
                    if !self.axis_cell(2, c[2], oz, &mut cell, &mut shift) {
                        continue;
                    }
                    f(self.flat(cell), shift);
                }
            }
        }
    }

    /// The candidates of [`for_each_half_run`](Self::for_each_half_run) for particle `i`, in
    /// the same order, as runs of slots of [`particles_by_cell`](Self::particles_by_cell)
    /// (into `runs`, cleared first): i's own cell from the slot after i's on (a cell lists its
    /// particles by increasing index, so these are its particles after i), then the cells of
    /// the forward half stencil, each run joined to the one before when it starts where that
    /// one ends with the same shift bits. Cells are stored z fastest, so along an open z axis
    /// a column of three cells is one run, and the own cell and the one above it another:
    /// five runs of ~6 particles instead of fourteen of ~2 on a dense bed, long enough for a
    /// four-lane test. Empty cells add nothing.
    #[inline]
    pub fn half_runs(&self, i: usize, runs: &mut Vec<SlotRun>) {
        runs.clear();
        let mut push = |start: usize, end: usize, shift: [f64; 3]| {
            if start == end {
                return;
            }
            if let Some(last) = runs.last_mut() {
                if last.end == start && last.shift.map(f64::to_bits) == shift.map(f64::to_bits) {
                    last.end = end;
                    return;
                }
            }
            runs.push(SlotRun { start, end, shift });
        };
        let c = self.particle_cell[i];
        let own = self.flat(c);
        push(self.particle_slot[i] as usize + 1, self.cell_start[own + 1] as usize, [0.0; 3]);
        self.for_each_forward_cell(c, |fl, shift| push(self.cell_start[fl] as usize, self.cell_start[fl + 1] as usize, shift));
    }

    /// Lees–Edwards candidates of particle `i` (at x coordinate `xi`, the value binned) when the
    /// z images are offset along x by `delta` \[m\]: call `f(j, shift, n)` for every particle `j`
    /// in the full 27-cell stencil, where `n` ∈ {−1, 0, 1} is the z image of `j` (its image
    /// displaced by n a3 = (nΔ, 0, nL_z)) and `shift` holds the x/y lattice shifts and the z
    /// shift −nL_z, but not the shear part, so that the candidate separation is
    /// `d = x_i − x_j + shift − (nΔ, 0, 0)`.
    ///
    /// For the cells across the top or bottom (n ≠ 0) the x columns searched are those around
    /// the column of x_i − nΔ (wrapped) instead of i's own column: any sheared image of j
    /// within a cell edge of x_i lies in one of them. Includes `i` itself; each (j, image) is
    /// visited at most once, so with a cutoff below half of every period each pair within the
    /// cutoff is found exactly once from each of its two particles. Requires periodic x, y, z.
    #[inline]
    pub fn for_each_sheared_candidate<F: FnMut(usize, [f64; 3], i8)>(&self, i: usize, xi: f64, delta: f64, mut f: F) {
        let c = self.particle_cell[i];
        let lx = self.period[0].expect("sheared candidates need a periodic x axis");
        let mut cell = [0usize; 3];
        let mut shift = [0.0f64; 3];
        for oz in -1i64..=1 {
            if !self.axis_cell(2, c[2], oz, &mut cell, &mut shift) {
                continue;
            }
            // shift_z = +L_z: j is seen at z_j − L_z, its image −a3 (n = −1); −L_z: n = +1.
            let n: i8 = if shift[2] > 0.0 {
                -1
            } else if shift[2] < 0.0 {
                1
            } else {
                0
            };
            // Column of x_i − nΔ wrapped into [0, L_x) by − m L_x; that wrap is part of the
            // lattice shift of every candidate seen from it.
            let (cx, base) = if n == 0 {
                (c[0], 0.0)
            } else {
                let xs = xi - n as f64 * delta;
                let m = (xs / lx).floor();
                let w = xs - m * lx;
                let col = (w * self.inv_size[0]).floor();
                let col = if col < 0.0 { 0 } else { (col as usize).min(self.n[0] - 1) };
                (col, -m * lx)
            };
            for ox in -1i64..=1 {
                if !self.axis_cell(0, cx, ox, &mut cell, &mut shift) {
                    continue;
                }
                let sx = shift[0] + base;
                for oy in -1i64..=1 {
                    if !self.axis_cell(1, c[1], oy, &mut cell, &mut shift) {
                        continue;
                    }
                    let fl = self.flat(cell);
                    let (a, b) = (self.cell_start[fl] as usize, self.cell_start[fl + 1] as usize);
                    let s = [sx, shift[1], shift[2]];
                    for &j in &self.cell_particles[a..b] {
                        f(j as usize, s, n);
                    }
                }
            }
        }
    }

    /// Resolve the neighbouring cell along axis `d` at offset `o`; false if it does not exist.
    #[inline]
    fn axis_cell(&self, d: usize, c: usize, o: i64, cell: &mut [usize; 3], shift: &mut [f64; 3]) -> bool {
        let n = self.n[d] as i64;
        let t = c as i64 + o;
        match self.period[d] {
            Some(l) => {
                // The image of cell t is seen at offset +l (t >= n) or −l (t < 0); d = x_i − (x_j ± l).
                let (wrapped, s) = if t < 0 {
                    (t + n, l)
                } else if t >= n {
                    (t - n, -l)
                } else {
                    (t, 0.0)
                };
                cell[d] = wrapped as usize;
                shift[d] = s;
                true
            }
            None => {
                if t < 0 || t >= n || (o != 0 && n == 1) {
                    return false;
                }
                cell[d] = t as usize;
                shift[d] = 0.0;
                true
            }
        }
    }
}
