//! 3D real-to-complex FFT on a \[z\]\[y\]\[x\] mesh (x fastest) as batched 1D transforms:
//! real-to-complex along x (realfft), complex along y and z (RustFFT), in `f64` or `f32`
//! ([`super::real::MeshReal`]; RustFFT's AVX kernels for `f32` run twice the lanes).
//!
//! The spectrum of a real M_x × M_y × M_z mesh is stored as its half along x: H = M_x/2 + 1
//! (rounded down) values k_x = 0…H−1 per (k_y, k_z) line, \[k_z\]\[k_y\]\[k_x\] order (k_x
//! fastest), length H M_y M_z; the other half follows from X(−k) = X(k)*. The inverse takes
//! such a half spectrum of a real field; the imaginary parts of its k_x = 0 and (M_x even)
//! k_x = M_x/2 values after the z and y passes are set to zero before the x pass (they vanish
//! for a Hermitian spectrum; for one that is not, the result is that of its Hermitian part
//! along x at those two frequencies).
//!
//! Plans are made once; line buffers and FFT scratch are owned and reused, so a transform
//! never allocates. Strided axes are gathered in blocks of columns into a line buffer
//! (a blocked transpose in 2×2 tiles with unchecked indices), transformed as one batch
//! and scattered back. (A Stockham FFT batched over whole rows, which needs no transposes,
//! measured 0.72 against 0.62 ms for the four transforms of a 24×24×54 mesh: RustFFT's
//! register-resident butterflies outweigh the transposes.) The forward transform can skip z-planes
//! that are known to be zero (the vacuum gap of a slab) in its x and y passes, and the
//! inverse can skip the y and x passes of planes whose values are not needed.
//! Conventions: forward X_k = Σ_n x_n e^{−2πi k·n/M}, inverse unnormalised (no 1/M).
//! Odd M_x works (realfft then uses a length-M_x complex transform; even is faster).
//!
//! Threads ([`Fft3d::set_pool`]): the plane passes split the z-planes, the z pass the
//! columns (in whole blocks of `BLOCK`), between the pool's workers, each with its own line
//! buffer and scratch. Every line is transformed by the same plan in the same block as on one
//! thread, so the result is the same bit for bit whatever the thread count.

use super::real::MeshReal;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// Columns gathered into one batch of the strided passes.
const BLOCK: usize = 16;

/// What the z pass does to each block of gathered columns: `op(block, c0, scratch)`, column
/// c0 + c of the matrix at c·rows of `block`.
type ColumnOp<'a, T> = dyn Fn(&mut [Complex<T>], usize, &mut [Complex<T>]) + Sync + 'a;

/// One worker's buffers: a block of gathered lines, one real x row (inverse output) and the
/// FFT scratch.
struct Work<T> {
    line: Vec<Complex<T>>,
    row: Vec<T>,
    scratch: Vec<Complex<T>>,
}

/// A planned 3D real-to-complex FFT of fixed shape `[m_x, m_y, m_z]`, in `T` (`f64` or
/// `f32`).
pub struct Fft3d<T: MeshReal = f64> {
    m: [usize; 3],
    /// Half length along x: m_x/2 + 1.
    h: usize,
    r2c: Arc<dyn RealToComplex<T>>,
    c2r: Arc<dyn ComplexToReal<T>>,
    /// Complex plans along y and z: forward, inverse.
    fwd: [Arc<dyn Fft<T>>; 2],
    inv: [Arc<dyn Fft<T>>; 2],
    /// One set of buffers per worker of `pool` (one without a pool).
    work: Vec<Work<T>>,
    pool: Option<Arc<rayon::ThreadPool>>,
}

impl<T: MeshReal> std::fmt::Debug for Fft3d<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Fft3d({:?})", self.m)
    }
}

impl<T: MeshReal> Fft3d<T> {
    /// Plans the transforms for mesh `m = [m_x, m_y, m_z]`.
    pub fn new(m: [usize; 3]) -> Fft3d<T> {
        let mut rplanner = RealFftPlanner::<T>::new();
        let r2c = rplanner.plan_fft_forward(m[0]);
        let c2r = rplanner.plan_fft_inverse(m[0]);
        let mut planner = FftPlanner::<T>::new();
        let fwd = [planner.plan_fft_forward(m[1]), planner.plan_fft_forward(m[2])];
        let inv = [planner.plan_fft_inverse(m[1]), planner.plan_fft_inverse(m[2])];
        let scratch_len = fwd
            .iter()
            .chain(inv.iter())
            .map(|f| f.get_inplace_scratch_len())
            .chain([r2c.get_scratch_len(), c2r.get_scratch_len()])
            .max()
            .unwrap_or(0);
        let mut f = Fft3d { m, h: m[0] / 2 + 1, r2c, c2r, fwd, inv, work: Vec::new(), pool: None };
        f.work.push(f.new_work(scratch_len));
        f
    }

    fn new_work(&self, scratch_len: usize) -> Work<T> {
        let zero = Complex::new(T::zero(), T::zero());
        Work { line: vec![zero; BLOCK * self.m[1].max(self.m[2]).max(1)], row: vec![T::zero(); self.m[0]], scratch: vec![zero; scratch_len] }
    }

    /// Runs the transforms on the workers of `pool` (`None`: on the calling thread). The
    /// result is the same bit for bit (module docs); the buffers for each worker are made here.
    pub fn set_pool(&mut self, pool: Option<Arc<rayon::ThreadPool>>) {
        let workers = pool.as_ref().map_or(1, |p| p.current_num_threads().max(1));
        let scratch_len = self.work[0].scratch.len();
        while self.work.len() < workers {
            let w = self.new_work(scratch_len);
            self.work.push(w);
        }
        self.work.truncate(workers);
        self.pool = pool;
    }

    /// Mesh shape.
    pub fn shape(&self) -> [usize; 3] {
        self.m
    }

    /// Number of k_x values stored per line of the half spectrum: m_x/2 + 1.
    pub fn half_x(&self) -> usize {
        self.h
    }

    /// Length of the half spectrum: (m_x/2 + 1) m_y m_z.
    pub fn spectrum_len(&self) -> usize {
        self.h * self.m[1] * self.m[2]
    }

    /// Forward transform of the real mesh `data` (length m_x m_y m_z; all zero afterwards,
    /// ready for the next charge assignment) into the half spectrum `spec`. Planes z with
    /// `!planes[z]` must be all zero on input (they are not read).
    pub fn forward(&mut self, data: &mut [T], spec: &mut [Complex<T>], planes: &[bool]) {
        self.forward_planes(data, spec, planes);
        self.forward_z(spec);
    }

    /// The first half of [`Fft3d::forward`]: the x and y passes of every z-plane, leaving
    /// `spec` in the mixed representation (k_x, k_y, z) (\[z\]\[k_y\]\[k_x\] order, as the spectrum)
    /// and `data` all zero. (Each row is cleared while it is in cache after its r2c, which
    /// uses it as scratch: cheaper than a separate pass over the mesh before the assignment.)
    pub fn forward_planes(&mut self, data: &mut [T], spec: &mut [Complex<T>], planes: &[bool]) {
        let [mx, my, mz] = self.m;
        let h = self.h;
        assert_eq!(data.len(), mx * my * mz);
        assert_eq!(spec.len(), h * my * mz);
        assert_eq!(planes.len(), mz);
        let (r2c, fwd) = (&*self.r2c, &*self.fwd[0]);
        let pass = |data: &mut [T], spec: &mut [Complex<T>], planes: &[bool], w: &mut Work<T>| {
            let (plane, hplane) = (mx * my, h * my);
            for (z, &full) in planes.iter().enumerate() {
                let sp = &mut spec[z * hplane..(z + 1) * hplane];
                if full {
                    let rp = &mut data[z * plane..(z + 1) * plane];
                    for (r, s) in rp.chunks_exact_mut(mx).zip(sp.chunks_exact_mut(h)) {
                        // Lengths match by construction, so this cannot fail.
                        r2c.process_with_scratch(r, s, &mut w.scratch).expect("r2c lengths");
                        r.fill(T::zero());
                    }
                    columns(sp, my, h, fwd, &mut w.line, &mut w.scratch);
                } else {
                    sp.fill(Complex::new(T::zero(), T::zero()));
                }
            }
        };
        match self.pool.as_deref() {
            Some(pool) if self.work.len() > 1 => {
                pool.install(|| split_planes(data, mx * my, spec, h * my, planes, &mut self.work, &pass));
            }
            _ => pass(data, spec, planes, &mut self.work[0]),
        }
    }

    /// The second half of [`Fft3d::forward`]: the z pass, from the mixed representation of
    /// [`Fft3d::forward_planes`] to the half spectrum.
    pub fn forward_z(&mut self, spec: &mut [Complex<T>]) {
        let hplane = self.h * self.m[1];
        assert_eq!(spec.len(), hplane * self.m[2]);
        let fft = &*self.fwd[1];
        Self::columns_on_pool(&mut self.work, self.pool.as_deref(), spec, self.m[2], hplane, &|buf, _, scratch| fft.process_with_scratch(buf, scratch));
    }

    /// [`Fft3d::forward_z`], the product with the real `g` (half-spectrum order, length
    /// [`Fft3d::spectrum_len`]; rounded to `T`) and [`Fft3d::inverse_z`] in one pass over the columns: from
    /// the mixed representation of ρ to that of the inverse z transform of g ρ̂, each block of
    /// columns transformed, multiplied and transformed back while in cache. The same bits as
    /// the three passes (each column meets the same plans and products), with two trips
    /// through the spectrum instead of six.
    pub fn convolve_z(&mut self, spec: &mut [Complex<T>], g: &[f64]) {
        let hplane = self.h * self.m[1];
        let mz = self.m[2];
        assert_eq!(spec.len(), hplane * mz);
        assert_eq!(g.len(), spec.len());
        let (fwd, inv) = (&*self.fwd[1], &*self.inv[1]);
        Self::columns_on_pool(&mut self.work, self.pool.as_deref(), spec, mz, hplane, &|buf, c0, scratch| {
            fwd.process_with_scratch(buf, scratch);
            // buf holds column c0 + c at c·m_z + k_z; its g is at k_z h m_y + c0 + c.
            for (c, col) in buf.chunks_exact_mut(mz).enumerate() {
                for (kz, v) in col.iter_mut().enumerate() {
                    *v *= T::of(g[kz * hplane + c0 + c]);
                }
            }
            inv.process_with_scratch(buf, scratch);
        });
    }

    /// The first half of [`Fft3d::inverse_rows`]: the z pass (unnormalised), from the half
    /// spectrum to the mixed representation (k_x, k_y, z).
    pub fn inverse_z(&mut self, spec: &mut [Complex<T>]) {
        let hplane = self.h * self.m[1];
        assert_eq!(spec.len(), hplane * self.m[2]);
        let fft = &*self.inv[1];
        Self::columns_on_pool(&mut self.work, self.pool.as_deref(), spec, self.m[2], hplane, &|buf, _, scratch| fft.process_with_scratch(buf, scratch));
    }

    /// The z pass: `op(block, c0, scratch)` on each block of [`BLOCK`] columns of the
    /// rows × cols matrix `data`, gathered (column c0 + c at c·rows) and scattered back,
    /// the columns split in whole blocks between the workers of `pool`.
    fn columns_on_pool(work: &mut [Work<T>], pool: Option<&rayon::ThreadPool>, data: &mut [Complex<T>], rows: usize, cols: usize, op: &ColumnOp<T>) {
        assert_eq!(data.len(), rows * cols);
        let at = crate::parallel::SharedMut::new(data);
        match pool {
            Some(pool) if work.len() > 1 => {
                let blocks = cols.div_ceil(BLOCK);
                let workers = work.len();
                pool.install(|| {
                    use rayon::prelude::*;
                    work.par_iter_mut().enumerate().for_each(|(t, w)| {
                        let (b0, b1) = (blocks * t / workers, blocks * (t + 1) / workers);
                        // SAFETY: the workers get disjoint column ranges of `data`, which
                        // outlives the pass; each touches only its own columns.
                        unsafe { columns_raw(at.as_ptr(), rows, cols, b0 * BLOCK..(b1 * BLOCK).min(cols), op, &mut w.line, &mut w.scratch) };
                    });
                });
            }
            _ => {
                let w = &mut work[0];
                // SAFETY: `data` holds rows × cols values (asserted above), borrowed exclusively.
                unsafe { columns_raw(at.as_ptr(), rows, cols, 0..cols, op, &mut w.line, &mut w.scratch) };
            }
        }
    }

    /// Inverse transform (unnormalised) of the half spectrum `spec` (used as scratch: its
    /// contents are garbage afterwards). Only planes z with `planes[z]` are completed: for
    /// each of their rows, `sink(z m_y + y, row)` receives the m_x real values of row (z, y).
    pub fn inverse_rows(&mut self, spec: &mut [Complex<T>], planes: &[bool], sink: impl FnMut(usize, &[T])) {
        self.inverse_z(spec);
        self.inverse_planes_rows(spec, planes, sink);
    }

    /// The second half of [`Fft3d::inverse_rows`]: the y and x passes of the planes z with
    /// `planes[z]`, from the mixed representation of [`Fft3d::inverse_z`], each row to `sink`.
    /// On the calling thread.
    pub fn inverse_planes_rows(&mut self, spec: &mut [Complex<T>], planes: &[bool], mut sink: impl FnMut(usize, &[T])) {
        let [mx, my, mz] = self.m;
        assert_eq!(spec.len(), self.h * my * mz);
        assert_eq!(planes.len(), mz);
        let hplane = self.h * my;
        let (c2r, inv) = (&*self.c2r, &*self.inv[0]);
        let w = &mut self.work[0];
        for z in 0..mz {
            if planes[z] {
                inverse_plane(&mut spec[z * hplane..(z + 1) * hplane], my, mx, c2r, inv, w, |y, row| sink(z * my + y, row));
            }
        }
    }

    /// As [`Fft3d::inverse_planes_rows`], on the pool's workers: the rows of the real mesh
    /// `out` (m_x values of `U` per row, \[z\]\[y\] order) of the planes with `planes[z]` receive
    /// `write(out_row, row)`; the others are left as they were.
    pub fn inverse_planes_into<U: Send>(&mut self, spec: &mut [Complex<T>], planes: &[bool], out: &mut [U], write: impl Fn(&mut [U], &[T]) + Sync) {
        let [mx, my, mz] = self.m;
        assert_eq!(spec.len(), self.h * my * mz);
        assert_eq!(out.len(), mx * my * mz);
        assert_eq!(planes.len(), mz);
        let (c2r, inv) = (&*self.c2r, &*self.inv[0]);
        let pass = |out: &mut [U], spec: &mut [Complex<T>], planes: &[bool], w: &mut Work<T>| {
            let (plane, hplane) = (mx * my, self.h * my);
            for (z, &need) in planes.iter().enumerate() {
                if need {
                    let o = &mut out[z * plane..(z + 1) * plane];
                    inverse_plane(&mut spec[z * hplane..(z + 1) * hplane], my, mx, c2r, inv, w, |y, row| write(&mut o[y * mx..(y + 1) * mx], row));
                }
            }
        };
        let pool = self.pool.clone();
        match pool.as_deref() {
            Some(pool) if self.work.len() > 1 => {
                let plane = mx * my;
                let hplane = self.h * my;
                let work = &mut self.work;
                pool.install(|| split_planes(out, plane, spec, hplane, planes, work, &pass));
            }
            _ => pass(out, spec, planes, &mut self.work[0]),
        }
    }

    /// As [`Fft3d::inverse_rows`], into the real mesh `out` (length m_x m_y m_z; planes z
    /// with `!planes[z]` are left as they were).
    pub fn inverse(&mut self, spec: &mut [Complex<T>], out: &mut [T], planes: &[bool]) {
        let mx = self.m[0];
        assert_eq!(out.len(), mx * self.m[1] * self.m[2]);
        self.inverse_rows(spec, planes, |r, row| out[r * mx..(r + 1) * mx].copy_from_slice(row));
    }
}

/// The inverse y pass of one plane (`sp`, h values per row, `my` rows) and the c2r x pass
/// of each row, row y to `sink(y, row)`.
fn inverse_plane<T: MeshReal>(sp: &mut [Complex<T>], my: usize, mx: usize, c2r: &dyn ComplexToReal<T>, inv: &dyn Fft<T>, w: &mut Work<T>, mut sink: impl FnMut(usize, &[T])) {
    let h = sp.len() / my;
    let nyquist = mx.is_multiple_of(2);
    columns(sp, my, h, inv, &mut w.line, &mut w.scratch);
    for (y, s) in sp.chunks_exact_mut(h).enumerate() {
        // Real for a Hermitian spectrum; c2r would ignore them anyway (module docs).
        s[0].im = T::zero();
        if nyquist {
            s[h - 1].im = T::zero();
        }
        c2r.process_with_scratch(s, &mut w.row, &mut w.scratch).expect("c2r lengths");
        sink(y, &w.row);
    }
}

/// Runs `pass(a, b, planes, work)` on consecutive groups of z-planes, one group per worker
/// (`work.len()` of them, by recursive halving on the current pool): `a` holds `a_plane`
/// values per plane, `b` `b_plane`. The groups hold equal numbers of planes with
/// `planes[z]` (the others cost next to nothing).
fn split_planes<A: Send, B: Send, T: Send>(a: &mut [A], a_plane: usize, b: &mut [B], b_plane: usize, planes: &[bool], work: &mut [Work<T>], pass: &(impl Fn(&mut [A], &mut [B], &[bool], &mut Work<T>) + Sync)) {
    if work.len() == 1 || planes.len() < 2 {
        return pass(a, b, planes, &mut work[0]);
    }
    let left_workers = work.len() / 2;
    let busy = planes.iter().filter(|&&p| p).count();
    let want = busy * left_workers / work.len();
    // The first plane after `want` busy ones (at least one plane on each side).
    let mut seen = 0;
    let mut cut = planes.len() - 1;
    for (z, &p) in planes.iter().enumerate() {
        if seen >= want && z > 0 {
            cut = z;
            break;
        }
        seen += p as usize;
    }
    let (a0, a1) = a.split_at_mut(cut * a_plane);
    let (b0, b1) = b.split_at_mut(cut * b_plane);
    let (p0, p1) = planes.split_at(cut);
    let (w0, w1) = work.split_at_mut(left_workers);
    rayon::join(|| split_planes(a0, a_plane, b0, b_plane, p0, w0, pass), || split_planes(a1, a_plane, b1, b_plane, p1, w1, pass));
}

/// `op(block, c0, scratch)` on the columns `range` of the rows × cols matrix at `data`, in
/// blocks of [`BLOCK`] from `range.start`, each gathered into `line` (column c0 + c at
/// c·rows) and scattered back (the z pass; [`columns`] with an FFT as `op`).
///
/// # Safety
/// `data` points to rows × cols values that no one else touches in the columns `range`
/// during the call.
unsafe fn columns_raw<T: MeshReal>(data: *mut Complex<T>, rows: usize, cols: usize, range: std::ops::Range<usize>, op: &ColumnOp<T>, line: &mut [Complex<T>], scratch: &mut [Complex<T>]) {
    let mut c0 = range.start;
    while c0 < range.end {
        let bw = BLOCK.min(range.end - c0);
        let buf = &mut line[..bw * rows];
        transpose_raw(data.add(c0), cols, buf.as_mut_ptr(), rows, rows, bw);
        op(buf, c0, scratch);
        transpose_raw(buf.as_ptr(), rows, data.add(c0), cols, bw, rows);
        c0 += bw;
    }
}

/// Transforms every column of the row-major `rows × cols` matrix `data` (length-`rows` FFT).
fn columns<T: MeshReal>(data: &mut [Complex<T>], rows: usize, cols: usize, fft: &dyn Fft<T>, line: &mut [Complex<T>], scratch: &mut [Complex<T>]) {
    assert_eq!(data.len(), rows * cols);
    // SAFETY: `data` holds rows × cols values (asserted above), borrowed exclusively.
    unsafe { columns_raw(data.as_mut_ptr(), rows, cols, 0..cols, &|buf, _, s| fft.process_with_scratch(buf, s), line, scratch) }
}

/// dst[c·ds + r] = src[r·ss + c] for r < nr, c < nc: the nr × nc block at `src` (row stride
/// `ss`) into `dst` transposed (row stride `ds`), in 2×2 tiles. In `perf` the checked element
/// loop it replaced took 16 % of an evaluation, this one 9–11 %; it waits on memory, and
/// 256-bit loads with lane permutes measured no faster.
///
/// # Safety
/// `src` is readable at r·ss + c and `dst` writable at c·ds + r for r < nr, c < nc, and
/// nothing else touches those values during the call.
#[inline]
unsafe fn transpose_raw<T: Copy>(src: *const Complex<T>, ss: usize, dst: *mut Complex<T>, ds: usize, nr: usize, nc: usize) {
    let (r2, c2) = (nr & !1, nc & !1);
    for r in (0..r2).step_by(2) {
        for c in (0..c2).step_by(2) {
            let (a0, a1) = (*src.add(r * ss + c), *src.add(r * ss + c + 1));
            let (b0, b1) = (*src.add((r + 1) * ss + c), *src.add((r + 1) * ss + c + 1));
            *dst.add(c * ds + r) = a0;
            *dst.add(c * ds + r + 1) = b0;
            *dst.add((c + 1) * ds + r) = a1;
            *dst.add((c + 1) * ds + r + 1) = b1;
        }
        for c in c2..nc {
            *dst.add(c * ds + r) = *src.add(r * ss + c);
            *dst.add(c * ds + r + 1) = *src.add((r + 1) * ss + c);
        }
    }
    for r in r2..nr {
        for c in 0..nc {
            *dst.add(c * ds + r) = *src.add(r * ss + c);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rustfft::num_complex::Complex64;

    /// Forward against the naive DFT (half spectrum, every stored value), then the inverse
    /// back to the input, with zero planes skipped on the way in and unneeded planes skipped
    /// on the way out; even and odd M_x.
    #[test]
    fn matches_naive_dft() {
        // Odd and even row and column counts, so that the transposes' pair and tail paths run.
        for m in [[4usize, 6, 10], [5, 6, 10], [6, 3, 5], [4, 7, 9]] {
            let n = m[0] * m[1] * m[2];
            let plane = m[0] * m[1];
            let mut data: Vec<f64> = (0..n).map(|i| ((i * 7919) % 13) as f64 - 6.0 + 0.25 * ((i * 104729) % 7) as f64).collect();
            // Zero two planes so that the skipping path is exercised.
            let mut planes = vec![true; m[2]];
            for z in [3usize, m[2] - 1] {
                planes[z] = false;
                data[z * plane..(z + 1) * plane].fill(0.0);
            }
            let orig = data.clone();
            let mut f = Fft3d::<f64>::new(m);
            let h = f.half_x();
            assert_eq!(h, m[0] / 2 + 1);
            // Garbage in the spectrum buffer must not leak through the skipped planes.
            let mut spec = vec![Complex64::new(1e3, -7.0); f.spectrum_len()];
            f.forward(&mut data, &mut spec, &planes);
            assert!(data.iter().all(|&v| v.to_bits() == 0), "{m:?}: the forward transform leaves the real mesh zero");
            let tp = 2.0 * std::f64::consts::PI;
            for kz in 0..m[2] {
                for ky in 0..m[1] {
                    for kx in 0..h {
                        let mut s = Complex64::new(0.0, 0.0);
                        for z in 0..m[2] {
                            for y in 0..m[1] {
                                for x in 0..m[0] {
                                    let ph = -tp * (kx as f64 * x as f64 / m[0] as f64 + ky as f64 * y as f64 / m[1] as f64 + kz as f64 * z as f64 / m[2] as f64);
                                    s += orig[(z * m[1] + y) * m[0] + x] * Complex64::from_polar(1.0, ph);
                                }
                            }
                        }
                        let got = spec[(kz * m[1] + ky) * h + kx];
                        assert!((got - s).norm() < 1e-10, "{m:?} {kx} {ky} {kz}: {got} vs {s}");
                    }
                }
            }
            // Inverse of everything.
            let all = vec![true; m[2]];
            let mut back = vec![0.0; n];
            let mut s2 = spec.clone();
            f.inverse(&mut s2, &mut back, &all);
            for i in 0..n {
                assert!((back[i] / n as f64 - orig[i]).abs() < 1e-12, "{m:?} at {i}");
            }
            // Inverse of some planes: those are right, the others untouched.
            let some: Vec<bool> = (0..m[2]).map(|z| z % 3 == 1).collect();
            let mut part = vec![-5.0; n];
            let mut s3 = spec.clone();
            f.inverse(&mut s3, &mut part, &some);
            for z in 0..m[2] {
                for i in z * plane..(z + 1) * plane {
                    if some[z] {
                        assert!((part[i] / n as f64 - orig[i]).abs() < 1e-12, "{m:?} at {i}");
                    } else {
                        assert_eq!(part[i], -5.0);
                    }
                }
            }
        }
    }

    /// The f32 transform is the f64 one rounded: forward and back within a few f32 ulps of
    /// the largest value (the rounding grows as √log M), with the zero planes skipped alike.
    #[test]
    fn single_precision_follows_the_double_transform() {
        for m in [[24usize, 24, 48], [5, 6, 10]] {
            let n = m[0] * m[1] * m[2];
            let data: Vec<f64> = (0..n).map(|i| ((i * 7919) % 1013) as f64 / 1013.0 - 0.3).collect();
            let planes = vec![true; m[2]];
            let (mut d64, mut d32) = (data.clone(), data.iter().map(|&x| x as f32).collect::<Vec<f32>>());
            let (mut f64t, mut f32t) = (Fft3d::<f64>::new(m), Fft3d::<f32>::new(m));
            let mut s64 = vec![Complex64::new(0.0, 0.0); f64t.spectrum_len()];
            let mut s32 = vec![Complex::<f32>::new(0.0, 0.0); f32t.spectrum_len()];
            f64t.forward(&mut d64, &mut s64, &planes);
            f32t.forward(&mut d32, &mut s32, &planes);
            let big = s64.iter().map(|c| c.norm()).fold(0.0, f64::max);
            let worst = s64.iter().zip(&s32).map(|(a, b)| (a - Complex64::new(b.re as f64, b.im as f64)).norm()).fold(0.0, f64::max);
            assert!(worst < 1e-6 * big, "{m:?}: forward differs by {worst:e} of {big:e}");
            let (mut b64, mut b32) = (vec![0.0f64; n], vec![0.0f32; n]);
            f64t.inverse(&mut s64, &mut b64, &planes);
            f32t.inverse(&mut s32, &mut b32, &planes);
            for i in 0..n {
                assert!((b32[i] as f64 / n as f64 - data[i]).abs() < 1e-6, "{m:?} at {i}: {} vs {}", b32[i] as f64 / n as f64, data[i]);
            }
        }
    }

    /// The fused z pass gives the bits of the forward z pass, the product and the inverse z
    /// pass, on one thread and on a pool (odd and even sizes, a partial last block).
    #[test]
    fn convolve_z_gives_the_bits_of_the_three_passes() {
        for m in [[6usize, 40, 12], [9, 7, 5]] {
            for threads in [None, Some(2)] {
                let mut f = Fft3d::<f64>::new(m);
                f.set_pool(threads.map(|t| Arc::new(rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap())));
                let len = f.spectrum_len();
                let spec: Vec<Complex64> = (0..len).map(|i| Complex64::new(((i * 31) % 11) as f64 - 5.3, ((i * 17) % 7) as f64 - 3.1)).collect();
                let g: Vec<f64> = (0..len).map(|i| 1.0 / (1.0 + ((i * 13) % 29) as f64)).collect();
                let mut three = spec.clone();
                f.forward_z(&mut three);
                for (v, &w) in three.iter_mut().zip(&g) {
                    *v = *v * w;
                }
                f.inverse_z(&mut three);
                let mut fused = spec.clone();
                f.convolve_z(&mut fused, &g);
                for (k, (a, b)) in three.iter().zip(&fused).enumerate() {
                    assert!(a.re.to_bits() == b.re.to_bits() && a.im.to_bits() == b.im.to_bits(), "{m:?} {threads:?} at {k}: {a} vs {b}");
                }
            }
        }
    }

    /// Non-zero imaginary parts at k_x = 0 and k_x = M_x/2 (which c2r cannot represent) give
    /// the real part of the full complex inverse of the Hermitian extension.
    #[test]
    fn inverse_ignores_imaginary_edge_values() {
        let m = [6usize, 4, 3];
        let mut f = Fft3d::<f64>::new(m);
        let h = f.half_x();
        let len = f.spectrum_len();
        let spec: Vec<Complex64> = (0..len).map(|i| Complex64::new(((i * 31) % 11) as f64 - 5.0, ((i * 17) % 7) as f64 - 3.0)).collect();
        let mut out = vec![0.0; m[0] * m[1] * m[2]];
        f.inverse(&mut spec.clone(), &mut out, &[true; 3]);
        // Reference: naive inverse over the half spectrum with Hermitian weights, edge values
        // first taken through the y and z inverse and then made real along x.
        let tp = 2.0 * std::f64::consts::PI;
        for z in 0..m[2] {
            for y in 0..m[1] {
                // Partial inverse in z and y for each kx.
                let mut line = vec![Complex64::new(0.0, 0.0); h];
                for kx in 0..h {
                    for kz in 0..m[2] {
                        for ky in 0..m[1] {
                            let ph = tp * (ky as f64 * y as f64 / m[1] as f64 + kz as f64 * z as f64 / m[2] as f64);
                            line[kx] += spec[(kz * m[1] + ky) * h + kx] * Complex64::from_polar(1.0, ph);
                        }
                    }
                }
                for x in 0..m[0] {
                    let mut v = line[0].re + line[h - 1].re * if x % 2 == 0 { 1.0 } else { -1.0 };
                    for kx in 1..h - 1 {
                        v += 2.0 * (line[kx] * Complex64::from_polar(1.0, tp * kx as f64 * x as f64 / m[0] as f64)).re;
                    }
                    let got = out[(z * m[1] + y) * m[0] + x];
                    assert!((got - v).abs() < 1e-10, "{x} {y} {z}: {got} vs {v}");
                }
            }
        }
    }
}
