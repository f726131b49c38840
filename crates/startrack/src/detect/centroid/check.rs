//! The stamp against the PSF model: outlier pixels (hot pixel, cosmic-ray hit, neighbour) are masked and the
//! star measured again, and the reported uncertainty is made honest.
//!
//! Algorithm ([`measure_checked`]):
//! 1. Measure with the chosen estimator ([`super::measure`]).
//! 2. Model the stamp: the pixel-integrated Gaussian ([`crate::detect::psf`]) at the measured position and
//!    width (IWC: the width it used, the second-moment estimate unless given; ROI: the second-moment width; fit:
//!    the fitted width), on the estimator's background, with the flux the least-squares amplitude of that shape
//!    (so masked pixels do not bias it). Each pixel's variance is the noise model's: the background noise, plus
//!    the model's shot noise when the gain is known.
//! 3. A pixel is an outlier when its residual is improbable, `z = (v - m) / sqrt(var) > k` (default 5), *and*
//!    clearly above the model, `v - m > 1/2 (m - b)` (light the star cannot have put there; this keeps the
//!    shot noise of a bright core from counting as an outlier when no gain is given). The worst outlier (not the
//!    stamp's protected peak pixel, the one the region passed the sharpness test with) is masked (set to NaN,
//!    which every estimator skips) and the star measured again; this repeats for at most [`MAX_REPAIRS`]
//!    pixels (a hit's track covers several).
//! 4. `chi2_red = sum z^2 / (n - 4)` over the unmasked pixels of the final measurement (4: position, flux and
//!    width or background). The caller reports `sqrt(sigma_stat^2 max(1, chi2_red) + floor^2)`.
//!
//! A star with a masked pixel is *repaired*; one that still has an outlier after [`MAX_REPAIRS`] masks is
//! *unreliable*.
//!
//! Cost: one model (2 (w + 1) `erfc`) and one pass over the stamp per star; a repair costs a new measurement.
//! No heap allocation (fixed arrays of [`MAX_STAMP_PX`]).
//!
//! Caveats: the model is a circular Gaussian; a real PSF's wider wings raise `chi2_red` for bright stars, which
//! then reads as a larger uncertainty (honest about the model, pessimistic about a good estimator).

use super::{Centroid, CentroidOptions, MAX_STAMP_PX, NoiseModel, Stamp, measure, moment_sigma};
use crate::detect::psf::axis_fractions;

/// Most pixels masked in one stamp.
pub const MAX_REPAIRS: usize = 4;
/// An outlier must exceed the model's excess over the background by this fraction as well.
const CLEARLY_ABOVE: f64 = 0.5;

/// How the stamp compares with the model.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ModelCheck {
    /// Reduced chi-square of the stamp about the model (NaN when too few pixels).
    pub chi2_red: f64,
    /// Index (`j * w + i`) of the worst outlier, if any pixel qualifies.
    pub worst: Option<usize>,
    /// Its normalised residual.
    pub worst_z: f64,
    /// Chi-square per pixel weighted by each pixel's position information `|grad m|^2 / var` (NaN when too
    /// few pixels): the variance inflation that applies to the centroid.
    pub chi2_pos: f64,
}

/// What [`measure_checked`] did to one star.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Quality {
    /// Reduced chi-square of the final measurement's stamp about the model (NaN if it could not be computed).
    pub chi2_red: f64,
    /// Pixels masked as outliers.
    pub n_masked: usize,
    /// An outlier remains after the last repair.
    pub unreliable: bool,
    /// [`ModelCheck::chi2_pos`] of the final measurement.
    pub chi2_pos: f64,
}

/// Compares `stamp` with the Gaussian model of `c` (module docs). `protect` (a stamp index) is never an
/// outlier. `k` is the outlier threshold in sigmas.
pub fn compare(stamp: &Stamp<'_>, noise: &NoiseModel, c: &Centroid, protect: Option<usize>, k: f64) -> ModelCheck {
    let (w, h) = (stamp.w, stamp.h);
    let s = if c.psf_sigma_px.is_finite() && c.psf_sigma_px > 0.0 {
        c.psf_sigma_px
    } else {
        moment_sigma(stamp, c.background_dn, c.x_px, c.y_px)
    };
    let none = ModelCheck { chi2_red: f64::NAN, worst: None, worst_z: 0.0, chi2_pos: f64::NAN };
    if !(s.is_finite() && c.x_px.is_finite() && c.y_px.is_finite() && stamp.is_valid()) {
        return none;
    }
    let (mut fx, mut fy) = ([0.0f64; MAX_STAMP_PX], [0.0f64; MAX_STAMP_PX]);
    let (mut dx, mut dy) = ([0.0f64; MAX_STAMP_PX], [0.0f64; MAX_STAMP_PX]);
    let mut ds = [0.0f64; MAX_STAMP_PX];
    axis_fractions(stamp.x0, w, c.x_px, s, &mut fx, &mut dx, &mut ds);
    axis_fractions(stamp.y0, h, c.y_px, s, &mut fy, &mut dy, &mut ds);
    let b = c.background_dn;
    let (amp, n) = ls_amplitude(stamp, b, &fx, &fy);
    if !amp.is_finite() || n <= 4 {
        return none;
    }
    let flux = amp.max(0.0);
    let (mut chi2, mut worst, mut worst_z) = (0.0f64, None, 0.0f64);
    let (mut q_sum, mut qz_sum, mut q2_sum) = (0.0f64, 0.0f64, 0.0f64);
    for j in 0..h {
        for i in 0..w {
            let v = stamp.v(i, j);
            if !v.is_finite() {
                continue;
            }
            let excess = flux * fx[i] * fy[j];
            let r = v - b - excess;
            let var = noise.variance(excess);
            let z = r / var.sqrt();
            chi2 += z * z;
            let (gx, gy) = (dx[i] * fy[j], fx[i] * dy[j]);
            let q = (gx * gx + gy * gy) / var;
            q_sum += q;
            q2_sum += q * q;
            qz_sum += q * z * z;
            let idx = j * w + i;
            if z > k && r > CLEARLY_ABOVE * excess && z > worst_z && protect != Some(idx) {
                worst = Some(idx);
                worst_z = z;
            }
        }
    }
    // The fitted position takes up part of the residuals exactly where the weights are largest: correct the
    // weighted mean for the two position parameters over the effective number of pixels.
    let n_eff = if q2_sum > 0.0 { q_sum * q_sum / q2_sum } else { 0.0 };
    let chi2_pos = if q_sum > 0.0 && n_eff > 4.0 { qz_sum / q_sum * n_eff / (n_eff - 2.0) } else { f64::NAN };
    ModelCheck { chi2_red: chi2 / (n - 4) as f64, worst, worst_z, chi2_pos }
}

/// Measures the star on `values` (a `w x h` stamp at frame corner `(x0, y0)`, modified in place: outliers are
/// set to NaN) with outlier repair (module docs). `k = None` skips the repair (the chi-square is still
/// computed). `None` when the estimator fails on the original stamp; a failed re-measurement keeps the last
/// good one.
pub fn measure_checked(
    values: &mut [f64],
    w: usize,
    h: usize,
    x0: f64,
    y0: f64,
    noise: &NoiseModel,
    opts: &CentroidOptions,
    protect: Option<usize>,
    k: Option<f64>,
) -> Option<(Centroid, Quality)> {
    let st = Stamp { values: &values[..w * h], w, h, x0, y0 };
    let mut c = measure(&st, noise, opts)?;
    let kk = k.unwrap_or(f64::INFINITY);
    let mut chk = compare(&st, noise, &c, protect, kk);
    let mut q = Quality::default();
    if k.is_some() {
        while let Some(idx) = chk.worst {
            if q.n_masked == MAX_REPAIRS {
                q.unreliable = true;
                break;
            }
            values[idx] = f64::NAN;
            q.n_masked += 1;
            let st = Stamp { values: &values[..w * h], w, h, x0, y0 };
            let Some(c2) = measure(&st, noise, opts) else {
                q.unreliable = true;
                break;
            };
            c = c2;
            chk = compare(&st, noise, &c, protect, kk);
        }
    }
    q.chi2_red = chk.chi2_red;
    q.chi2_pos = chk.chi2_pos;
    Some((c, q))
}

/// Least-squares amplitude `A` of the separable shape `fx[i] fy[j]` over `b` on the finite pixels of `stamp`, and
/// how many pixels that is; `A` is NaN when the shape has no weight there.
fn ls_amplitude(stamp: &Stamp<'_>, b: f64, fx: &[f64], fy: &[f64]) -> (f64, usize) {
    let (mut num, mut den, mut n) = (0.0f64, 0.0f64, 0usize);
    for j in 0..stamp.h {
        for i in 0..stamp.w {
            let v = stamp.v(i, j);
            if v.is_finite() {
                let u = fx[i] * fy[j];
                num += u * (v - b);
                den += u * u;
                n += 1;
            }
        }
    }
    (if den > 0.0 { num / den } else { f64::NAN }, n)
}

/// Least-squares PSF width (Gaussian sigma, pixels) of the star at the known position `(x, y)` on `stamp`: the
/// pixel-integrated Gaussian `b + A g_s` (`b = noise.background_dn`) fitted in `(A, s)` by Gauss-Newton from
/// `s0`, each pixel weighted by the noise model's variance at the current model. Unlike the second moments, the
/// fit is not widened by the noise of the wing pixels (simulated 1 px PSF: moment widths 1.3-1.5 px at SNR 10-40,
/// fitted 1.0). `None` when it does not converge within 12 steps, the amplitude is not positive or the width
/// leaves `[0.3, min(w, h) / 3]`.
pub fn fit_width(stamp: &Stamp<'_>, noise: &NoiseModel, x: f64, y: f64, s0: f64) -> Option<f64> {
    let (w, h) = (stamp.w, stamp.h);
    let hi = (w.min(h) as f64 / 3.0).max(0.3);
    if !(x.is_finite() && y.is_finite() && s0.is_finite() && stamp.is_valid()) {
        return None;
    }
    let (mut fx, mut fy) = ([0.0f64; MAX_STAMP_PX], [0.0f64; MAX_STAMP_PX]);
    let (mut dx, mut dy) = ([0.0f64; MAX_STAMP_PX], [0.0f64; MAX_STAMP_PX]);
    let (mut sx, mut sy) = ([0.0f64; MAX_STAMP_PX], [0.0f64; MAX_STAMP_PX]);
    let b = noise.background_dn;
    let mut s = s0.clamp(0.3, hi);
    let mut amp = f64::NAN;
    for _ in 0..12 {
        axis_fractions(stamp.x0, w, x, s, &mut fx, &mut dx, &mut sx);
        axis_fractions(stamp.y0, h, y, s, &mut fy, &mut dy, &mut sy);
        if !amp.is_finite() {
            // Start from the linear least-squares amplitude at s0.
            amp = ls_amplitude(stamp, b, &fx, &fy).0;
            if !(amp > 0.0) {
                return None;
            }
        }
        // Normal equations in (A, s).
        let (mut aa, mut as_, mut ss, mut ra, mut rs) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for j in 0..h {
            for i in 0..w {
                let v = stamp.v(i, j);
                if !v.is_finite() {
                    continue;
                }
                let u = fx[i] * fy[j];
                let ju = amp * (sx[i] * fy[j] + fx[i] * sy[j]);
                let wt = 1.0 / noise.variance(amp * u);
                let r = v - b - amp * u;
                aa += wt * u * u;
                as_ += wt * u * ju;
                ss += wt * ju * ju;
                ra += wt * u * r;
                rs += wt * ju * r;
            }
        }
        let det = aa * ss - as_ * as_;
        if !(det > 0.0) {
            return None;
        }
        let da = (ss * ra - as_ * rs) / det;
        let ds = (aa * rs - as_ * ra) / det;
        amp += da;
        s = (s + ds.clamp(-0.5 * s, 0.5 * s)).clamp(0.3, hi);
        if !(amp > 0.0) {
            return None;
        }
        if ds.abs() < 1e-3 {
            return (s > 0.3 && s < hi).then_some(s);
        }
    }
    None
}

/// The reported 1-sigma: `sqrt(sigma_stat^2 max(1, chi2_red) + floor^2)` (a NaN `chi2_red` counts as 1).
#[inline]
pub fn honest_sigma(sigma_stat: f64, chi2_red: f64, floor_px: f64) -> f64 {
    let infl = if chi2_red > 1.0 { chi2_red } else { 1.0 };
    (sigma_stat * sigma_stat * infl + floor_px * floor_px).sqrt()
}
