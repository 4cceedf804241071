//! 3D complex FFT on a [z][y][x] mesh (x fastest) as batched 1D RustFFT transforms.
//!
//! Plans are made once; line buffers and FFT scratch are owned and reused, so a transform
//! never allocates. Strided axes are gathered in blocks of columns into a line buffer,
//! transformed as one batch and scattered back. The forward transform can skip z-planes
//! that are known to be zero (the vacuum gap of a slab) in its x and y passes, and the
//! inverse can skip the x and y passes of planes whose values are not needed.
//! Conventions: forward X_k = Σ_n x_n e^{−2πi k·n/M}, inverse unnormalised (no 1/M).

use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

const BLOCK: usize = 16;

/// A planned 3D FFT of fixed shape `[m_x, m_y, m_z]`.
pub struct Fft3d {
    m: [usize; 3],
    fwd: [Arc<dyn Fft<f64>>; 3],
    inv: [Arc<dyn Fft<f64>>; 3],
    line: Vec<Complex64>,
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
        let mut planner = FftPlanner::<f64>::new();
        let fwd = m.map(|n| planner.plan_fft_forward(n));
        let inv = m.map(|n| planner.plan_fft_inverse(n));
        let scratch_len = fwd.iter().chain(inv.iter()).map(|f| f.get_inplace_scratch_len()).max().unwrap_or(0);
        let line_len = BLOCK * m[1].max(m[2]).max(1);
        Fft3d { m, fwd, inv, line: vec![Complex64::new(0.0, 0.0); line_len], scratch: vec![Complex64::new(0.0, 0.0); scratch_len] }
    }

    /// Mesh shape.
    pub fn shape(&self) -> [usize; 3] {
        self.m
    }

    /// In-place forward transform; planes z with `!planes[z]` must be all zero on input.
    pub fn forward(&mut self, data: &mut [Complex64], planes: &[bool]) {
        let [mx, my, mz] = self.m;
        let plane = mx * my;
        assert_eq!(data.len(), plane * mz);
        for z in 0..mz {
            if planes[z] {
                let p = &mut data[z * plane..(z + 1) * plane];
                self.fwd[0].process_with_scratch(p, &mut self.scratch);
                columns(p, my, mx, &*self.fwd[1], &mut self.line, &mut self.scratch);
            }
        }
        columns(data, mz, plane, &*self.fwd[2], &mut self.line, &mut self.scratch);
    }

    /// In-place inverse transform (unnormalised); on output only planes z with `planes[z]`
    /// hold valid values.
    pub fn inverse(&mut self, data: &mut [Complex64], planes: &[bool]) {
        let [mx, my, mz] = self.m;
        let plane = mx * my;
        assert_eq!(data.len(), plane * mz);
        columns(data, mz, plane, &*self.inv[2], &mut self.line, &mut self.scratch);
        for z in 0..mz {
            if planes[z] {
                let p = &mut data[z * plane..(z + 1) * plane];
                columns(p, my, mx, &*self.inv[1], &mut self.line, &mut self.scratch);
                self.inv[0].process_with_scratch(p, &mut self.scratch);
            }
        }
    }
}

/// Transforms every column of the row-major `rows × cols` matrix `data` (length-`rows` FFT).
fn columns(data: &mut [Complex64], rows: usize, cols: usize, fft: &dyn Fft<f64>, line: &mut [Complex64], scratch: &mut [Complex64]) {
    let mut c0 = 0;
    while c0 < cols {
        let bw = BLOCK.min(cols - c0);
        let buf = &mut line[..bw * rows];
        for r in 0..rows {
            let row = &data[r * cols + c0..r * cols + c0 + bw];
            for (c, v) in row.iter().enumerate() {
                buf[c * rows + r] = *v;
            }
        }
        fft.process_with_scratch(buf, scratch);
        for r in 0..rows {
            let row = &mut data[r * cols + c0..r * cols + c0 + bw];
            for (c, v) in row.iter_mut().enumerate() {
                *v = buf[c * rows + r];
            }
        }
        c0 += bw;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_naive_dft() {
        let m = [4usize, 6, 10];
        let n = m[0] * m[1] * m[2];
        let mut data: Vec<Complex64> = (0..n).map(|i| Complex64::new(((i * 7919) % 13) as f64 - 6.0, ((i * 104729) % 7) as f64)).collect();
        // Zero two planes so that the skipping path is exercised.
        let plane = m[0] * m[1];
        let mut planes = vec![true; m[2]];
        for z in [3usize, 7] {
            planes[z] = false;
            for v in &mut data[z * plane..(z + 1) * plane] {
                *v = Complex64::new(0.0, 0.0);
            }
        }
        let orig = data.clone();
        let mut f = Fft3d::new(m);
        f.forward(&mut data, &planes);
        let tp = 2.0 * std::f64::consts::PI;
        for &(kx, ky, kz) in &[(0usize, 0usize, 0usize), (1, 2, 3), (3, 5, 9), (2, 0, 7)] {
            let mut s = Complex64::new(0.0, 0.0);
            for z in 0..m[2] {
                for y in 0..m[1] {
                    for x in 0..m[0] {
                        let ph = -tp * (kx as f64 * x as f64 / m[0] as f64 + ky as f64 * y as f64 / m[1] as f64 + kz as f64 * z as f64 / m[2] as f64);
                        s += orig[(z * m[1] + y) * m[0] + x] * Complex64::from_polar(1.0, ph);
                    }
                }
            }
            let got = data[(kz * m[1] + ky) * m[0] + kx];
            assert!((got - s).norm() < 1e-10, "{kx} {ky} {kz}: {got} vs {s}");
        }
        let all = vec![true; m[2]];
        f.inverse(&mut data, &all);
        for i in 0..n {
            assert!((data[i] / n as f64 - orig[i]).norm() < 1e-12);
        }
    }
}
