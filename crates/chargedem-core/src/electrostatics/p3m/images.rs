//! Removal of the z-images from the slab mesh: the mesh part of P3M on a box of height L_z,
//! periodic in z, made that of the 2D-periodic slab for every lateral mode k_∥ ≠ 0.
//!
//! For a lateral mode k_∥ (k = |k_∥|) the mesh's reciprocal kernel e^{−K²/4α²}/(ε0 K²),
//! summed over k_z = 2πn/L_z, is in z the lattice sum L_z Σ_n K_1(Δ + n L_z) of the
//! single-slab kernel K_1(z) = (1/2π)∫dk_z e^{−(k² + k_z²)/4α²}/(ε0(k² + k_z²)) e^{ik_z z},
//! which equals e^{−k|z|}/(2ε0 k) up to O(e^{−α²z²}). With the charges of the mesh within
//! one period (no stencil wraps in z) and every image at least g' = 5/α away, the images
//! n ≠ 0 of two mesh planes z_a, z_b (Δ = z_a − z_b, |Δ| < L_z) sum exactly to
//!
//!   L_z Σ_{n≠0} K_1(Δ + n L_z) = L_z [e^{k(Δ − L_z)} + e^{−k(Δ + L_z)}] / (2ε0 k (1 − e^{−kL_z})),
//!
//! separable in z_a and z_b. So, in the mixed representation ρ_b(k_∥) (x and y transformed,
//! z not) of the mesh charge, the image potential is
//!
//!   φ_c(k_∥, z_a) = −c_k [e^{k(z_a − L_z)} A + e^{−k z_a} B],
//!   A = Σ_b e^{−k z_b} ρ_b,  B = Σ_b e^{k(z_b − L_z)} ρ_b,
//!   c_k = L_z / (2ε0 k (1 − e^{−kL_z}) Û_x²(k_x) Û_y²(k_y) β²(k)),
//!
//! which is subtracted before the inverse y and x passes; Û_d = sinc^p(π n_d/M_d) and
//! β = (sinh(k h_z/2)/(k h_z/2))^p undo the assignment and interpolation of the B-spline
//! of order p (the lateral and the z moment of the spline, for the slowly varying modes
//! that carry the images). Its field is E_c = −∇φ_c: −i k_x φ_c, −i k_y φ_c and
//! c_k k [e^{k(z_a − L_z)} A − e^{−k z_a} B]; its energy (1/2V) Σ_{k_∥} w (−2 c_k Re(A* B)).
//! The mode k_∥ = 0 is the Ballenegger–Arnold–Cerdà term's (in `super`); there is no other
//! approximation than the mesh's own, so the vacuum gap no longer grows with the lateral
//! period: L_z = H + (p + 1) h_z + 5/α ([`slab_gap`]) suffices, against H + max(L_x, L_y) for
//! the bare image decay e^{−2π g/L}.
//!
//! This is the electrostatic layer correction of Arnold, de Joannis and Holm, J. Chem. Phys.
//! 117, 2496 (2002), evaluated on the mesh: their image sums over the particles become two
//! sums over the M_z planes of each mode, and the correction costs one pass over the mixed
//! spectrum per transform instead of O(N) per mode. Units: lengths \[m\], k [1/m], c_k in the
//! units of the influence function (`influence`), [m³/(F/m)] per mesh normalisation.

use super::real::MeshReal;
use crate::units::EPSILON_0;
use rustfft::num_complex::{Complex, Complex64};
use std::f64::consts::PI;

/// Smallest distance between a mesh plane and any z-image of another, in units of 1/α:
/// the Gaussian part of the kernel left out of the image sums is then below e^{−25}.
pub const IMAGE_CLEARANCE_ALPHA: f64 = 5.0;

/// Empty height \[m\] that the slab box needs beyond the z extent of the charges for the
/// image correction to hold: the two half-stencils of order `order` at spacing `hz` \[m\]
/// plus one spacing, and [`IMAGE_CLEARANCE_ALPHA`]/α (`alpha` [1/m]).
pub fn slab_gap(alpha: f64, order: usize, hz: f64) -> f64 {
    IMAGE_CLEARANCE_ALPHA / alpha + (order + 1) as f64 * hz
}

/// Modes whose image amplitude e^{−k g'} (relative to the mode's direct interaction, g' the
/// clearance) is below this are not corrected: their images change the forces by less than
/// 1e-12 of F_rms, far below any accuracy the tuner reaches.
const NEGLIGIBLE: f64 = 1e-12;

/// Modes per task of the threaded sweeps.
const MODE_CHUNK: usize = 256;

/// One lateral mode of the half spectrum that carries images (its plane index and e^{−k h_z},
/// which the sweeps read, are kept apart in [`ImageCorrection`]).
#[derive(Clone, Copy, Debug)]
struct Mode {
    /// |k_∥| [1/m].
    k: f64,
    /// c_k (module docs).
    c: f64,
    /// The ik operators D_x, D_y [1/m] (zero at a Nyquist index, as in `influence`).
    d: [f64; 2],
    /// Hermitian weight of the half spectrum (1 or 2).
    w: f64,
}

/// The image correction of one slab mesh ([`ImageCorrection::new`]), with its scratch.
#[derive(Clone, Debug)]
pub struct ImageCorrection {
    modes: Vec<Mode>,
    mz: usize,
    /// Elements per z-plane of the mixed representation: H M_y.
    plane: usize,
    /// Per mode, in `modes` order: its index within a z-plane of the mixed representation
    /// (k_y index × H + k_x index) and e^{−k h_z}.
    at: Vec<usize>,
    step: Vec<f64>,
    /// A and B per mode, from the last [`ImageCorrection::gather`].
    a: Vec<Complex64>,
    b: Vec<Complex64>,
    /// The factors of [`ImageCorrection::add`] (scratch).
    fa: Vec<Complex64>,
    fb: Vec<Complex64>,
    /// Running exponentials per mode (scratch): e^{−k z_a} or e^{k(z_a − L_z)} at the plane
    /// of the sweep.
    run: Vec<f64>,
}

fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-8 {
        1.0 - x * x / 6.0
    } else {
        x.sin() / x
    }
}

impl ImageCorrection {
    /// The modes of a slab box `l` = (L_x, L_y, L_z) \[m\] on mesh `m` (half spectrum along
    /// x, H = M_x/2 + 1), order `order`, whose images are at least `clearance` \[m\] from
    /// any mesh plane of charge (L_z less the occupied height): those with e^{−k g'} above
    /// `NEGLIGIBLE`.
    pub fn new(l: [f64; 3], m: [usize; 3], order: usize, clearance: f64) -> ImageCorrection {
        let hx = m[0] / 2 + 1;
        let hz = l[2] / m[2] as f64;
        let p = order as i32;
        let (mut modes, mut at, mut step) = (Vec::new(), Vec::new(), Vec::new());
        for jy in 0..m[1] {
            let ny = super::influence::signed(jy, m[1]);
            for jx in 0..hx {
                let nx = jx as i64;
                if nx == 0 && ny == 0 {
                    continue;
                }
                let kx = 2.0 * PI * nx as f64 / l[0];
                let ky = 2.0 * PI * ny as f64 / l[1];
                let k = kx.hypot(ky);
                if (-k * clearance.max(0.0)).exp() < NEGLIGIBLE {
                    continue;
                }
                let ux = sinc(PI * nx as f64 / m[0] as f64).powi(p);
                let uy = sinc(PI * ny as f64 / m[1] as f64).powi(p);
                let s = 0.5 * k * hz;
                let beta = (s.sinh() / s).powi(p);
                let deconv = (ux * uy * beta).powi(2);
                let c = l[2] / (2.0 * EPSILON_0 * k * (-(-k * l[2]).exp_m1()) * deconv);
                let nyq = |j: usize, md: usize| md.is_multiple_of(2) && 2 * j == md;
                let d = [if nyq(jx, m[0]) { 0.0 } else { kx }, if nyq(jy, m[1]) { 0.0 } else { ky }];
                let w = super::influence::hermitian_weight(jx, m[0]);
                modes.push(Mode { k, c, d, w });
                at.push(jy * hx + jx);
                step.push((-k * hz).exp());
            }
        }
        let n = modes.len();
        let zero = Complex64::new(0.0, 0.0);
        ImageCorrection { modes, mz: m[2], plane: hx * m[1], at, step, a: vec![zero; n], b: vec![zero; n], fa: vec![zero; n], fb: vec![zero; n], run: vec![0.0; n] }
    }

    /// Number of corrected lateral modes.
    pub fn modes(&self) -> usize {
        self.modes.len()
    }

    /// One sweep over the planes a with `planes[a]`: `op(a, e)` with e[k] = e^{−k z_a} (`up`
    /// false: a ascending from 1 at a = 0) or e^{k(z_a − L_z)} (`up` true: a descending from
    /// e^{−k h_z} at a = M_z − 1), each by recurrence from the end where it is largest, so
    /// that neither underflows where it matters. Plane by plane, so that the spectrum is read
    /// in memory order.
    #[inline(always)]
    fn sweep(steps: &[f64], run: &mut [f64], planes: &[bool], up: bool, mut op: impl FnMut(usize, &[f64])) {
        let mz = planes.len();
        for (r, s) in run.iter_mut().zip(steps) {
            *r = if up { *s } else { 1.0 };
        }
        for i in 0..mz {
            let z = if up { mz - 1 - i } else { i };
            if planes[z] {
                op(z, run);
            }
            for (r, s) in run.iter_mut().zip(steps) {
                *r *= s;
            }
        }
    }

    /// The image sums A, B of every mode from the mixed representation `mixed` of the mesh
    /// charge (\[z\]\[k_y\]\[k_x\], after the x and y passes; sums in f64 whatever `T`); planes with
    /// `!planes[a]` are zero. With `pool`, the modes are split between its workers (each
    /// mode's sums are formed as on one thread: the same bits).
    pub fn gather<T: MeshReal>(&mut self, mixed: &[Complex<T>], planes: &[bool], pool: Option<&rayon::ThreadPool>) {
        let plane = self.plane;
        assert_eq!(mixed.len(), self.mz * plane);
        assert_eq!(planes.len(), self.mz);
        let Self { at, step, a, b, run, .. } = self;
        let sums = |at: &[usize], step: &[f64], a: &mut [Complex64], b: &mut [Complex64], run: &mut [f64]| {
            for (acc, up) in [(a, false), (b, true)] {
                acc.fill(Complex64::new(0.0, 0.0));
                Self::sweep(step, run, planes, up, |z, e| {
                    let row = &mixed[z * plane..(z + 1) * plane];
                    for ((s, &j), &x) in acc.iter_mut().zip(at.iter()).zip(e) {
                        *s += Complex64::new(row[j].re.f64(), row[j].im.f64()) * x;
                    }
                });
            }
        };
        match pool {
            Some(pool) if at.len() > MODE_CHUNK => {
                use rayon::prelude::*;
                pool.install(|| {
                    at.par_chunks(MODE_CHUNK).zip(step.par_chunks(MODE_CHUNK)).zip(a.par_chunks_mut(MODE_CHUNK)).zip(b.par_chunks_mut(MODE_CHUNK)).zip(run.par_chunks_mut(MODE_CHUNK)).for_each(|((((at, step), a), b), run)| sums(at, step, a, b, run))
                });
            }
            _ => sums(at, step, a, b, run),
        }
    }

    /// Σ over the half spectrum of w Σ_a ρ_a* φ_c(z_a), i.e. 2V times the image energy \[J\]
    /// (module docs), from the sums of the last [`ImageCorrection::gather`].
    pub fn energy_sum(&self) -> f64 {
        self.modes.iter().zip(self.a.iter().zip(&self.b)).map(|(m, (a, b))| -2.0 * m.w * m.c * (a.conj() * b).re).sum()
    }

    /// Adds the image potential φ_c (component `None`) or its field E_c along x, y, z
    /// (`Some(0 | 1 | 2)`) to `mixed`, the mixed representation after the inverse z pass,
    /// on the planes with `planes[a]`. With `pool`, the modes are split between its workers
    /// (each writes its own modes' values: the same bits). Each term is formed in f64 and
    /// rounded to `T` as it is added.
    pub fn add<T: MeshReal>(&mut self, mixed: &mut [Complex<T>], planes: &[bool], component: Option<usize>, pool: Option<&rayon::ThreadPool>) {
        let plane = self.plane;
        assert_eq!(mixed.len(), self.mz * plane);
        assert_eq!(planes.len(), self.mz);
        // φ_c = −c (A e^{k(z − L)} + B e^{−kz}); E_x,y = −i D φ_c;
        // E_z = c k (A e^{k(z − L)} − B e^{−kz}): per mode, the factors of B e^{−kz} (swept
        // upwards) and of A e^{k(z − L)} (swept downwards).
        for ((m, (fa, fb)), (a, b)) in self.modes.iter().zip(self.fa.iter_mut().zip(self.fb.iter_mut())).zip(self.a.iter().zip(&self.b)) {
            let (ka, kb) = match component {
                None => (Complex64::new(-m.c, 0.0), Complex64::new(-m.c, 0.0)),
                Some(c @ (0 | 1)) => (Complex64::new(0.0, m.c * m.d[c]), Complex64::new(0.0, m.c * m.d[c])),
                Some(_) => (Complex64::new(m.c * m.k, 0.0), Complex64::new(-m.c * m.k, 0.0)),
            };
            *fa = ka * a;
            *fb = kb * b;
        }
        let Self { at, step, fa, fb, run, .. } = self;
        let out = crate::parallel::SharedMut::new(mixed);
        let terms = |at: &[usize], step: &[f64], fa: &[Complex64], fb: &[Complex64], run: &mut [f64]| {
            for (f, up) in [(fb, false), (fa, true)] {
                Self::sweep(step, run, planes, up, |z, e| {
                    for ((&c, &j), &x) in f.iter().zip(at.iter()).zip(e) {
                        // SAFETY: each mode has its own place j in a plane (distinct over the
                        // modes), and each mode one worker.
                        let (o, v) = (unsafe { out.get(z * plane + j) }, c * x);
                        o.re += T::of(v.re);
                        o.im += T::of(v.im);
                    }
                });
            }
        };
        match pool {
            Some(pool) if at.len() > MODE_CHUNK => {
                use rayon::prelude::*;
                pool.install(|| {
                    at.par_chunks(MODE_CHUNK).zip(step.par_chunks(MODE_CHUNK)).zip(fa.par_chunks(MODE_CHUNK)).zip(fb.par_chunks(MODE_CHUNK)).zip(run.par_chunks_mut(MODE_CHUNK)).for_each(|((((at, step), fa), fb), run)| terms(at, step, fa, fb, run))
                });
            }
            _ => terms(at, step, fa, fb, run),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The separable sweeps equal the direct double sum over plane pairs of the image kernel
    /// L_z Σ_{n≠0} e^{−k|Δ + n L_z|}/(2ε0k) (times the deconvolution), for the potential, the
    /// three field components and the energy sum.
    #[test]
    fn sweeps_equal_the_direct_image_sums() {
        let (l, m, p) = ([3e-3, 4e-3, 5e-3], [6usize, 8, 10], 4);
        let mut im = ImageCorrection::new(l, m, p, 1e-3);
        assert!(im.modes() > 0);
        let plane = (m[0] / 2 + 1) * m[1];
        let planes: Vec<bool> = (0..m[2]).map(|z| (2..8).contains(&z)).collect();
        let rho: Vec<Complex64> = (0..plane * m[2]).map(|i| if planes[i / plane] { Complex64::new((0.7 * i as f64).sin(), (1.3 * i as f64).cos()) } else { Complex64::new(0.0, 0.0) }).collect();
        im.gather(&rho, &planes, None);
        let hz = l[2] / m[2] as f64;
        let direct = |mode: &Mode, at: usize, za: usize, deriv: bool| -> Complex64 {
            let mut s = Complex64::new(0.0, 0.0);
            for zb in 0..m[2] {
                let d = (za as f64 - zb as f64) * hz;
                let (u, v) = ((mode.k * (d - l[2])).exp(), (-mode.k * (d + l[2])).exp());
                // φ kernel u + v; −∂_z of it: −k(u − v).
                s += rho[zb * plane + at] * if deriv { -mode.k * (u - v) } else { u + v };
            }
            -mode.c * s
        };
        let mut energy = 0.0;
        for component in [None, Some(0), Some(1), Some(2)] {
            let mut out = vec![Complex64::new(0.0, 0.0); plane * m[2]];
            im.add(&mut out, &planes, component, None);
            for (mode, &at) in im.modes.iter().zip(&im.at) {
                for za in 0..m[2] {
                    let phi = direct(mode, at, za, false);
                    let want = match component {
                        None => phi,
                        Some(c @ (0 | 1)) => Complex64::new(0.0, -mode.d[c]) * phi,
                        Some(_) => direct(mode, at, za, true),
                    };
                    let got = out[za * plane + at];
                    if !planes[za] {
                        assert_eq!(got, Complex64::new(0.0, 0.0));
                        continue;
                    }
                    assert!((got - want).norm() <= 1e-12 * want.norm().max(mode.c.abs() * 1e-3), "{component:?} mode {at} plane {za}: {got} vs {want}");
                    if component.is_none() {
                        energy += mode.w * (rho[za * plane + at].conj() * phi).re;
                    }
                }
            }
        }
        let sum = im.energy_sum();
        assert!((sum - energy).abs() <= 1e-12 * energy.abs(), "energy sum {sum} vs {energy}");
    }
}
