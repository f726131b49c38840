//! The pixel-integrated Gaussian point-spread function, one axis at a time.
//!
//! Algorithm: a Gaussian PSF of standard deviation `sigma` (pixels) centred at `mu` puts the fraction
//! `Phi((e1 - mu)/sigma) - Phi((e0 - mu)/sigma)` of its light in the pixel spanning `[e0, e1]` along one axis
//! (`Phi` the standard normal CDF, evaluated with `erfc` so the tails keep their relative precision). The 2-D
//! fraction is the product of the two axes, and adjacent pixels share an edge, so a `n x n` stamp model costs
//! `2 (n + 1)` CDF evaluations instead of `2 n^2`. Derivatives with respect to `mu` and `sigma` come in closed
//! form. This is the one implementation of the formula: the Gaussian fit, the Cramer-Rao bound and the S-curve
//! calibration all use it.
//!
//! Caveats: the PSF is circular and exactly Gaussian; a real lens PSF has wider wings.

use std::f64::consts::{FRAC_1_SQRT_2, PI};

/// Standard normal CDF.
#[inline]
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z * FRAC_1_SQRT_2)
}

/// Standard normal density.
#[inline]
pub fn normal_pdf(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * PI).sqrt()
}

/// Both tails of the standard normal at `z`, `(Phi(z), 1 - Phi(z))`, from one `erfc` evaluated on the side
/// where the tail is small (so that tail keeps its relative precision; the other is `1 -` it).
#[inline]
fn tails(z: f64) -> (f64, f64) {
    if z > 0.0 {
        let q = 0.5 * libm::erfc(z * FRAC_1_SQRT_2);
        (1.0 - q, q)
    } else {
        let p = 0.5 * libm::erfc(-z * FRAC_1_SQRT_2);
        (p, 1.0 - p)
    }
}

/// Fraction between the standardised edges `a0 < a1` from their [`tails`] `t0`, `t1`.
#[inline]
fn fraction_from_tails(a0: f64, t0: (f64, f64), t1: (f64, f64)) -> f64 {
    if a0 > 0.0 {
        // Both in the upper tail: difference of upper-tail probabilities keeps precision.
        t0.1 - t1.1
    } else {
        t1.0 - t0.0
    }
}

/// Fraction of a unit 1-D Gaussian (centre `mu`, width `sigma`) falling in `[e0, e1]`.
#[inline]
pub fn pixel_fraction(e0: f64, e1: f64, mu: f64, sigma: f64) -> f64 {
    let (a0, a1) = ((e0 - mu) / sigma, (e1 - mu) / sigma);
    fraction_from_tails(a0, tails(a0), tails(a1))
}

/// Pixel fractions of one axis for the `n` unit pixels starting at edge `e0` (pixel `k` spans
/// `[e0 + k, e0 + k + 1]`), with derivatives with respect to the centre `mu` and the width `sigma`.
/// Writes `n` values into each of `f`, `df_dmu`, `df_dsigma` (which must hold at least `n`).
/// Each of the `n + 1` pixel edges costs one `erfc` and one `exp`, shared by the two pixels it bounds.
pub fn axis_fractions(
    e0: f64,
    n: usize,
    mu: f64,
    sigma: f64,
    f: &mut [f64],
    df_dmu: &mut [f64],
    df_dsigma: &mut [f64],
) {
    let mut a_prev = (e0 - mu) / sigma;
    let mut t_prev = tails(a_prev);
    let mut pdf_prev = normal_pdf(a_prev);
    for (k, ((fk, dk), sk)) in f.iter_mut().zip(df_dmu.iter_mut()).zip(df_dsigma.iter_mut()).take(n).enumerate() {
        let a = (e0 + (k + 1) as f64 - mu) / sigma;
        let t = tails(a);
        let pdf = normal_pdf(a);
        *fk = fraction_from_tails(a_prev, t_prev, t);
        *dk = (pdf_prev - pdf) / sigma;
        *sk = (a_prev * pdf_prev - a * pdf) / sigma;
        a_prev = a;
        t_prev = t;
        pdf_prev = pdf;
    }
}

/// Renders a noise-free star into a `w x h` stamp whose top-left pixel spans `[0, 1] x [0, 1]` (so the
/// project's convention holds inside the stamp): `background + flux * fraction(i, j)`, row-major.
/// `out` must hold at least `w * h` values. The deterministic reference the tests and the S-curve use.
pub fn render_gaussian(out: &mut [f64], w: usize, h: usize, x: f64, y: f64, sigma: f64, flux: f64, background: f64) {
    for j in 0..h {
        let fy = pixel_fraction(j as f64, (j + 1) as f64, y, sigma);
        for i in 0..w {
            let fx = pixel_fraction(i as f64, (i + 1) as f64, x, sigma);
            out[j * w + i] = background + flux * fx * fy;
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn fractions_sum_to_one_and_derivatives_match_differences() {
        let n = 21;
        let (mut f, mut dm, mut ds) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        axis_fractions(-10.0, n, 0.3, 1.1, &mut f, &mut dm, &mut ds);
        assert!((f.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let h = 1e-6;
        let (mut f2, mut d2, mut s2) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        axis_fractions(-10.0, n, 0.3 + h, 1.1, &mut f2, &mut d2, &mut s2);
        let (mut f3, mut d3, mut s3) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        axis_fractions(-10.0, n, 0.3, 1.1 + h, &mut f3, &mut d3, &mut s3);
        for k in 0..n {
            assert!(((f2[k] - f[k]) / h - dm[k]).abs() < 1e-5);
            assert!(((f3[k] - f[k]) / h - ds[k]).abs() < 1e-5);
        }
        // Far tail keeps relative precision.
        let t = pixel_fraction(9.0, 10.0, 0.0, 1.0);
        assert!(t > 0.0 && t < 1e-18);
    }
}
