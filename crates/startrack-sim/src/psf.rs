//! Point-spread functions, integrated over pixels into small stamps.
//!
//! # Algorithm
//!
//! A [`Psf`] gives the fraction of a point source's flux that lands in each pixel of a [`Stamp`] (a small
//! rectangle of the frame around the star). [`GaussianPsf`] (the default, a defocused star) integrates exactly
//! over each pixel: it is separable, and the fraction in pixel column `i` is
//! `fx_i = (erf((i + 1 - cx) / (sqrt 2 sigma)) - erf((i - cx) / (sqrt 2 sigma))) / 2` (likewise in y), so a stamp
//! costs `w + h + 2` erf calls and `w h` products. Other shapes implement [`Psf::density`] only and get
//! 5 x 5-point Gauss-Legendre integration per pixel from the default [`Psf::accumulate`] ([`MoffatPsf`] is one).
//!
//! Pixel convention: pixel `(col, row)` covers `[col, col + 1) x [row, row + 1)`; its centre is
//! `(col + 0.5, row + 0.5)`.
//!
//! # Caveats
//!
//! The PSF is cut at [`Psf::support_radius_px`] (a square of half-width R around the centre): the flux outside
//! (1e-6 for the Gaussian's default 5 sigma) is lost, not renormalised, so the stamp sum is the true enclosed
//! energy. Gauss-Legendre integration of a shape much narrower than a pixel is inaccurate; use a closed form.

use std::fmt;

use startrack::detect::psf::pixel_fraction;

use crate::error::{Result, SimError, require_positive};

/// A rectangle of pixels with one `f64` value each (flux fractions or electrons), row-major.
#[derive(Debug, Clone, Default)]
pub struct Stamp {
    /// First column (may be negative before clipping).
    pub x0: i64,
    /// First row.
    pub y0: i64,
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    /// Values, row-major, `height * width`.
    pub values: Vec<f64>,
    scratch: Vec<f64>,
}

impl Stamp {
    /// An empty stamp (buffers grow on first use and are reused).
    pub fn new() -> Self {
        Stamp::default()
    }

    /// Resizes to the rectangle `[x0, x0 + width) x [y0, y0 + height)` and zeroes it.
    pub fn reset(&mut self, x0: i64, y0: i64, width: usize, height: usize) {
        self.x0 = x0;
        self.y0 = y0;
        self.width = width;
        self.height = height;
        self.values.clear();
        self.values.resize(width * height, 0.0);
    }

    /// Sum of the values.
    pub fn sum(&self) -> f64 {
        self.values.iter().sum()
    }

    /// Value of frame pixel `(col, row)`, 0 outside the stamp.
    pub fn get(&self, col: i64, row: i64) -> f64 {
        let (i, j) = (col - self.x0, row - self.y0);
        if i < 0 || j < 0 || i >= self.width as i64 || j >= self.height as i64 {
            0.0
        } else {
            self.values[j as usize * self.width + i as usize]
        }
    }
}

/// A point-spread function: the distribution of one point source's light on the focal plane.
pub trait Psf: Send + Sync + fmt::Debug {
    /// Half-width, px, of the square around the centre outside which the flux is neglected.
    fn support_radius_px(&self) -> f64;

    /// Surface density at offset `(dx, dy)` px from the centre, per px^2 (integrates to 1 over the plane).
    fn density(&self, dx_px: f64, dy_px: f64) -> f64;

    /// Adds `weight` times the pixel-integrated flux fractions of a source centred at `(cx, cy)` px to `stamp`
    /// (only the stamp's own pixels within the support). Default: 5 x 5 Gauss-Legendre points per pixel on
    /// [`Psf::density`].
    fn accumulate(&self, cx: f64, cy: f64, weight: f64, stamp: &mut Stamp) {
        const X: [f64; 5] =
            [-0.906_179_845_938_664, -0.538_469_310_105_683, 0.0, 0.538_469_310_105_683, 0.906_179_845_938_664];
        const W: [f64; 5] = [
            0.236_926_885_056_189,
            0.478_628_670_499_366,
            0.568_888_888_888_889,
            0.478_628_670_499_366,
            0.236_926_885_056_189,
        ];
        let (i0, i1, j0, j1) = support_range(self.support_radius_px(), cx, cy, stamp);
        for j in j0..j1 {
            let yc = (stamp.y0 + j as i64) as f64 + 0.5 - cy;
            for i in i0..i1 {
                let xc = (stamp.x0 + i as i64) as f64 + 0.5 - cx;
                let mut acc = 0.0;
                for (a, wa) in X.iter().zip(&W) {
                    for (b, wb) in X.iter().zip(&W) {
                        acc += wa * wb * self.density(xc + 0.5 * a, yc + 0.5 * b);
                    }
                }
                stamp.values[j * stamp.width + i] += weight * 0.25 * acc;
            }
        }
    }
}

/// Stamp index ranges `[i0, i1) x [j0, j1)` of the pixels within `radius` of `(cx, cy)`.
fn support_range(radius: f64, cx: f64, cy: f64, stamp: &Stamp) -> (usize, usize, usize, usize) {
    let clampi = |v: f64, n: usize| -> usize { v.clamp(0.0, n as f64) as usize };
    let i0 = clampi((cx - radius).floor() - stamp.x0 as f64, stamp.width);
    let i1 = clampi((cx + radius).floor() + 1.0 - stamp.x0 as f64, stamp.width);
    let j0 = clampi((cy - radius).floor() - stamp.y0 as f64, stamp.height);
    let j1 = clampi((cy + radius).floor() + 1.0 - stamp.y0 as f64, stamp.height);
    (i0, i1.max(i0), j0, j1.max(j0))
}

/// Circular Gaussian PSF of standard deviation `sigma_px`, integrated exactly over pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussianPsf {
    sigma_px: f64,
    support_sigmas: f64,
}

impl GaussianPsf {
    /// A Gaussian of rms radius `sigma_px` per axis (finite, > 0 and <= 1000), cut at 5 sigma.
    pub fn new(sigma_px: f64) -> Result<Self> {
        require_positive("psf_sigma_px", sigma_px)?;
        if sigma_px > 1000.0 {
            return Err(SimError::invalid("psf_sigma_px", sigma_px, "> 0 and <= 1000"));
        }
        Ok(GaussianPsf { sigma_px, support_sigmas: 5.0 })
    }

    /// The same Gaussian cut at `k` sigma instead (in [1, 40]; flux lost outside: `1 - erf(k / sqrt 2)^2`).
    pub fn with_support_sigmas(self, k: f64) -> Result<Self> {
        if !(k.is_finite() && (1.0..=40.0).contains(&k)) {
            return Err(SimError::invalid("support_sigmas", k, "finite, >= 1 and <= 40"));
        }
        Ok(GaussianPsf { support_sigmas: k, ..self })
    }

    /// Standard deviation per axis, px.
    pub fn sigma_px(&self) -> f64 {
        self.sigma_px
    }
}

/// Appends to `out` the fractions of a unit 1-D Gaussian (centre `c`, width `sigma`) in the pixels
/// `[x0 + i, x0 + i + 1)`, `i in i0..i1`, using the core's one implementation of the pixel-integrated Gaussian
/// ([`startrack::detect::psf::pixel_fraction`]).
fn push_gaussian_fractions_1d(c: f64, sigma: f64, x0: i64, i0: usize, i1: usize, out: &mut Vec<f64>) {
    for i in i0..i1 {
        let e0 = (x0 + i as i64) as f64;
        out.push(pixel_fraction(e0, e0 + 1.0, c, sigma));
    }
}

impl Psf for GaussianPsf {
    fn support_radius_px(&self) -> f64 {
        self.support_sigmas * self.sigma_px
    }

    fn density(&self, dx_px: f64, dy_px: f64) -> f64 {
        let s2 = self.sigma_px * self.sigma_px;
        (-(dx_px * dx_px + dy_px * dy_px) / (2.0 * s2)).exp() / (2.0 * std::f64::consts::PI * s2)
    }

    fn accumulate(&self, cx: f64, cy: f64, weight: f64, stamp: &mut Stamp) {
        let (i0, i1, j0, j1) = support_range(self.support_radius_px(), cx, cy, stamp);
        if i0 == i1 || j0 == j1 {
            return;
        }
        let mut f = std::mem::take(&mut stamp.scratch);
        f.clear();
        push_gaussian_fractions_1d(cy, self.sigma_px, stamp.y0, j0, j1, &mut f);
        push_gaussian_fractions_1d(cx, self.sigma_px, stamp.x0, i0, i1, &mut f);
        let (fy, fx) = f.split_at(j1 - j0);
        for (jj, &wy) in fy.iter().enumerate() {
            let start = (j0 + jj) * stamp.width;
            let row = &mut stamp.values[start + i0..start + i1];
            let wy = weight * wy;
            for (v, &wx) in row.iter_mut().zip(fx) {
                *v += wy * wx;
            }
        }
        stamp.scratch = f;
    }
}

/// Moffat PSF `(beta - 1) / (pi alpha^2) (1 + r^2 / alpha^2)^-beta`, a seeing- or scatter-like profile with
/// wider wings than a Gaussian; pixel integration by Gauss-Legendre quadrature; cut where 1e-4 of the flux is
/// outside the circle of the support radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoffatPsf {
    alpha_px: f64,
    beta: f64,
}

impl MoffatPsf {
    /// From the full width at half maximum (px, in (0, 1000]) and `beta` (> 1, <= 100).
    pub fn new(fwhm_px: f64, beta: f64) -> Result<Self> {
        require_positive("fwhm_px", fwhm_px)?;
        if fwhm_px > 1000.0 {
            return Err(SimError::invalid("fwhm_px", fwhm_px, "> 0 and <= 1000"));
        }
        if !(beta.is_finite() && beta > 1.0 && beta <= 100.0) {
            return Err(SimError::invalid("beta", beta, "finite, > 1 and <= 100"));
        }
        let alpha_px = fwhm_px / (2.0 * (2f64.powf(1.0 / beta) - 1.0).sqrt());
        Ok(MoffatPsf { alpha_px, beta })
    }
}

impl Psf for MoffatPsf {
    fn support_radius_px(&self) -> f64 {
        // Enclosed fraction within r is 1 - (1 + r^2/alpha^2)^(1 - beta); solve for 1e-4 outside.
        self.alpha_px * ((1e-4f64).powf(1.0 / (1.0 - self.beta)) - 1.0).sqrt()
    }

    fn density(&self, dx_px: f64, dy_px: f64) -> f64 {
        let a2 = self.alpha_px * self.alpha_px;
        (self.beta - 1.0) / (std::f64::consts::PI * a2) * (1.0 + (dx_px * dx_px + dy_px * dy_px) / a2).powf(-self.beta)
    }
}

#[cfg(test)]
#[allow(clippy::expect_used, clippy::unwrap_used)]
mod tests {
    use super::*;

    /// Midpoint-rule integral of `psf.density` over pixel `(col, row)` with `m x m` points.
    fn numeric_pixel(psf: &dyn Psf, cx: f64, cy: f64, col: i64, row: i64, m: usize) -> f64 {
        let h = 1.0 / m as f64;
        let mut acc = 0.0;
        for a in 0..m {
            for b in 0..m {
                let x = col as f64 + (a as f64 + 0.5) * h - cx;
                let y = row as f64 + (b as f64 + 0.5) * h - cy;
                acc += psf.density(x, y);
            }
        }
        acc * h * h
    }

    #[test]
    fn gaussian_pixel_integral_matches_numeric_integration() {
        for &(sigma, cx, cy) in &[(0.6, 10.3, 7.81), (1.0, 10.5, 10.5), (2.2, 9.97, 11.02)] {
            let psf = GaussianPsf::new(sigma).expect("valid");
            let mut st = Stamp::new();
            st.reset(0, 0, 24, 24);
            psf.accumulate(cx, cy, 1.0, &mut st);
            for row in 4..18 {
                for col in 4..18 {
                    let num = numeric_pixel(&psf, cx, cy, col, row, 400);
                    assert!(
                        (st.get(col, row) - num).abs() < 2e-6,
                        "sigma {sigma} ({col},{row}): {} vs {num}",
                        st.get(col, row)
                    );
                }
            }
        }
    }

    #[test]
    fn moffat_quadrature_matches_numeric_integration_and_sums_to_one() {
        let psf = MoffatPsf::new(3.0, 3.5).expect("valid");
        let mut st = Stamp::new();
        let r = psf.support_radius_px().ceil() as i64 + 2;
        st.reset(50 - r, 50 - r, 2 * r as usize + 1, 2 * r as usize + 1);
        psf.accumulate(50.2, 50.7, 1.0, &mut st);
        for (col, row) in [(50, 50), (51, 50), (48, 53), (55, 50)] {
            let num = numeric_pixel(&psf, 50.2, 50.7, col, row, 400);
            assert!((st.get(col, row) - num).abs() < 1e-5 * num.max(1e-3), "({col},{row})");
        }
        // 1e-4 outside the support circle, somewhat less outside the square stamp.
        assert!((st.sum() - 1.0).abs() < 1.5e-4, "sum {}", st.sum());
    }

    #[test]
    fn gaussian_wide_stamp_sums_to_one() {
        let psf = GaussianPsf::new(1.3).and_then(|p| p.with_support_sigmas(12.0)).expect("valid");
        let mut st = Stamp::new();
        st.reset(0, 0, 64, 64);
        psf.accumulate(31.37, 30.82, 1.0, &mut st);
        assert!((st.sum() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn bad_sigma_names_the_field() {
        let err = GaussianPsf::new(-1.0).expect_err("negative sigma");
        assert!(err.to_string().contains("psf_sigma_px"));
    }
}
