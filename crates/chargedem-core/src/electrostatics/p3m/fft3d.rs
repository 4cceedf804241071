//! 3D real-to-complex FFT on a [z][y][x] mesh (x fastest) as batched 1D transforms:
//! real-to-complex along x (realfft), complex along y and z (RustFFT).
//!
//! The spectrum of a real M_x × M_y × M_z mesh is stored as its half along x: H = M_x/2 + 1
//! (rounded down) values k_x = 0…H−1 per (k_y, k_z) line, [k_z][k_y][k_x] order (k_x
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

use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

const BLOCK: usize = 16;

/// A planned 3D real-to-complex FFT of fixed shape `[m_x, m_y, m_z]`.
pub struct Fft3d {
    m: [usize; 3],
    /// Half length along x: m_x/2 + 1.
    h: usize,
    r2c: Arc<dyn RealToComplex<f64>>,
    c2r: Arc<dyn ComplexToReal<f64>>,
    /// Complex plans along y and z: forward, inverse.
    fwd: [Arc<dyn Fft<f64>>; 2],
    inv: [Arc<dyn Fft<f64>>; 2],
    line: Vec<Complex64>,
    /// One real x row (inverse output).
    row: Vec<f64>,
    scratch: Vec<Complex64>,
}

impl std::fmt::Debug for Fft3d {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Fft3d({:?})", self.m)
    }
}

impl Fft3d {
    /// Plans the transforms for mesh `m = [m_x, m_y, m_z]`.
    pub fn new(m: [usize; 3]) -> Fft3d {
        let mut rplanner = RealFftPlanner::<f64>::new();
        let r2c = rplanner.plan_fft_forward(m[0]);
        let c2r = rplanner.plan_fft_inverse(m[0]);
        let mut planner = FftPlanner::<f64>::new();
        let fwd = [planner.plan_fft_forward(m[1]), planner.plan_fft_forward(m[2])];
        let inv = [planner.plan_fft_inverse(m[1]), planner.plan_fft_inverse(m[2])];
        let scratch_len = fwd
            .iter()
            .chain(inv.iter())
            .map(|f| f.get_inplace_scratch_len())
            .chain([r2c.get_scratch_len(), c2r.get_scratch_len()])
            .max()
            .unwrap_or(0);
        let line_len = BLOCK * m[1].max(m[2]).max(1);
        let zero = Complex64::new(0.0, 0.0);
        Fft3d { m, h: m[0] / 2 + 1, r2c, c2r, fwd, inv, line: vec![zero; line_len], row: vec![0.0; m[0]], scratch: vec![zero; scratch_len] }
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

    /// Forward transform of the real mesh `data` (length m_x m_y m_z, used as scratch: its
    /// contents are garbage afterwards) into the half spectrum `spec`. Planes z with
    /// `!planes[z]` must be all zero on input (they are not read).
    pub fn forward(&mut self, data: &mut [f64], spec: &mut [Complex64], planes: &[bool]) {
        self.forward_planes(data, spec, planes);
        self.forward_z(spec);
    }

    /// The first half of [`Fft3d::forward`]: the x and y passes of every z-plane, leaving
    /// `spec` in the mixed representation (k_x, k_y, z) ([z][k_y][k_x] order, as the spectrum).
    pub fn forward_planes(&mut self, data: &mut [f64], spec: &mut [Complex64], planes: &[bool]) {
        let [mx, my, mz] = self.m;
        let h = self.h;
        assert_eq!(data.len(), mx * my * mz);
        assert_eq!(spec.len(), h * my * mz);
        assert_eq!(planes.len(), mz);
        let (plane, hplane) = (mx * my, h * my);
        for z in 0..mz {
            let sp = &mut spec[z * hplane..(z + 1) * hplane];
            if planes[z] {
                let rp = &mut data[z * plane..(z + 1) * plane];
                for (r, s) in rp.chunks_exact_mut(mx).zip(sp.chunks_exact_mut(h)) {
                    // Lengths match by construction, so this cannot fail.
                    self.r2c.process_with_scratch(r, s, &mut self.scratch).expect("r2c lengths");
                }
                columns(sp, my, h, &*self.fwd[0], &mut self.line, &mut self.scratch);
            } else {
                sp.fill(Complex64::new(0.0, 0.0));
            }
        }
    }

    /// The second half of [`Fft3d::forward`]: the z pass, from the mixed representation of
    /// [`Fft3d::forward_planes`] to the half spectrum.
    pub fn forward_z(&mut self, spec: &mut [Complex64]) {
        let hplane = self.h * self.m[1];
        assert_eq!(spec.len(), hplane * self.m[2]);
        columns(spec, self.m[2], hplane, &*self.fwd[1], &mut self.line, &mut self.scratch);
    }

    /// The first half of [`Fft3d::inverse_rows`]: the z pass (unnormalised), from the half
    /// spectrum to the mixed representation (k_x, k_y, z).
    pub fn inverse_z(&mut self, spec: &mut [Complex64]) {
        let hplane = self.h * self.m[1];
        assert_eq!(spec.len(), hplane * self.m[2]);
        columns(spec, self.m[2], hplane, &*self.inv[1], &mut self.line, &mut self.scratch);
    }

    /// Inverse transform (unnormalised) of the half spectrum `spec` (used as scratch: its
    /// contents are garbage afterwards). Only planes z with `planes[z]` are completed: for
    /// each of their rows, `sink(z m_y + y, row)` receives the m_x real values of row (z, y).
    pub fn inverse_rows(&mut self, spec: &mut [Complex64], planes: &[bool], sink: impl FnMut(usize, &[f64])) {
        self.inverse_z(spec);
        self.inverse_planes_rows(spec, planes, sink);
    }

    /// The second half of [`Fft3d::inverse_rows`]: the y and x passes of the planes z with
    /// `planes[z]`, from the mixed representation of [`Fft3d::inverse_z`], each row to `sink`.
    pub fn inverse_planes_rows(&mut self, spec: &mut [Complex64], planes: &[bool], mut sink: impl FnMut(usize, &[f64])) {
        let [mx, my, mz] = self.m;
        let h = self.h;
        assert_eq!(spec.len(), h * my * mz);
        assert_eq!(planes.len(), mz);
        let hplane = h * my;
        let nyquist = mx % 2 == 0;
        for z in 0..mz {
            if planes[z] {
                let sp = &mut spec[z * hplane..(z + 1) * hplane];
                columns(sp, my, h, &*self.inv[0], &mut self.line, &mut self.scratch);
                for (y, s) in sp.chunks_exact_mut(h).enumerate() {
                    // Real for a Hermitian spectrum; c2r would ignore them anyway (module docs).
                    s[0].im = 0.0;
                    if nyquist {
                        s[h - 1].im = 0.0;
                    }
                    self.c2r.process_with_scratch(s, &mut self.row, &mut self.scratch).expect("c2r lengths");
                    sink(z * my + y, &self.row);
                }
            }
        }
    }

    /// As [`Fft3d::inverse_rows`], into the real mesh `out` (length m_x m_y m_z; planes z
    /// with `!planes[z]` are left as they were).
    pub fn inverse(&mut self, spec: &mut [Complex64], out: &mut [f64], planes: &[bool]) {
        let mx = self.m[0];
        assert_eq!(out.len(), mx * self.m[1] * self.m[2]);
        self.inverse_rows(spec, planes, |r, row| out[r * mx..(r + 1) * mx].copy_from_slice(row));
    }
}

/// Transforms every column of the row-major `rows × cols` matrix `data` (length-`rows` FFT).
fn columns(data: &mut [Complex64], rows: usize, cols: usize, fft: &dyn Fft<f64>, line: &mut [Complex64], scratch: &mut [Complex64]) {
    assert_eq!(data.len(), rows * cols);
    let mut c0 = 0;
    while c0 < cols {
        let bw = BLOCK.min(cols - c0);
        let buf = &mut line[..bw * rows];
        transpose(&data[c0..], cols, buf, rows, rows, bw);
        fft.process_with_scratch(buf, scratch);
        transpose(buf, rows, &mut data[c0..], cols, bw, rows);
        c0 += bw;
    }
}

/// dst[c·ds + r] = src[r·ss + c] for r < nr, c < nc: the nr × nc block at the start of
/// `src` (row stride `ss`) into `dst` transposed (row stride `ds`), in 2×2 tiles with the
/// bounds checked once. In `perf` the checked element loop it replaced took 16 % of an
/// evaluation, this one 9–11 %; it waits on memory, and 256-bit loads with lane permutes
/// measured no faster.
#[inline]
fn transpose(src: &[Complex64], ss: usize, dst: &mut [Complex64], ds: usize, nr: usize, nc: usize) {
    if nr == 0 || nc == 0 {
        return;
    }
    assert!(src.len() >= (nr - 1) * ss + nc && dst.len() >= (nc - 1) * ds + nr);
    let (r2, c2) = (nr & !1, nc & !1);
    // SAFETY: every index read is (r, c) with r < nr, c < nc, i.e. ≤ (nr−1) ss + nc − 1 <
    // src.len(); every index written ≤ (nc−1) ds + nr − 1 < dst.len() (asserted above).
    unsafe {
        for r in (0..r2).step_by(2) {
            for c in (0..c2).step_by(2) {
                let (a0, a1) = (*src.get_unchecked(r * ss + c), *src.get_unchecked(r * ss + c + 1));
                let (b0, b1) = (*src.get_unchecked((r + 1) * ss + c), *src.get_unchecked((r + 1) * ss + c + 1));
                *dst.get_unchecked_mut(c * ds + r) = a0;
                *dst.get_unchecked_mut(c * ds + r + 1) = b0;
                *dst.get_unchecked_mut((c + 1) * ds + r) = a1;
                *dst.get_unchecked_mut((c + 1) * ds + r + 1) = b1;
            }
            for c in c2..nc {
                *dst.get_unchecked_mut(c * ds + r) = *src.get_unchecked(r * ss + c);
                *dst.get_unchecked_mut(c * ds + r + 1) = *src.get_unchecked((r + 1) * ss + c);
            }
        }
        for r in r2..nr {
            for c in 0..nc {
                *dst.get_unchecked_mut(c * ds + r) = *src.get_unchecked(r * ss + c);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
            let mut f = Fft3d::new(m);
            let h = f.half_x();
            assert_eq!(h, m[0] / 2 + 1);
            // Garbage in the spectrum buffer must not leak through the skipped planes.
            let mut spec = vec![Complex64::new(1e3, -7.0); f.spectrum_len()];
            f.forward(&mut data, &mut spec, &planes);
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

    /// Non-zero imaginary parts at k_x = 0 and k_x = M_x/2 (which c2r cannot represent) give
    /// the real part of the full complex inverse of the Hermitian extension.
    #[test]
    fn inverse_ignores_imaginary_edge_values() {
        let m = [6usize, 4, 3];
        let mut f = Fft3d::new(m);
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
