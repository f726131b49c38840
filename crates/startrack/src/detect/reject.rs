//! Telling stars from what is not a star: hot pixels, cosmic-ray / proton hits, saturation and streaks.
//!
//! Algorithm:
//! - **Sharpness** (hot pixels and cosmic rays): light that went through the optics is spread by the PSF, so
//!   along each axis the brightest pixel of a star exceeds its brighter neighbour on that axis by at most
//!   the ratio `f0 / f1` of a Gaussian of the narrowest expected width `sigma_min` (`f0` the central-pixel
//!   fraction with the star centred, `f1` the next pixel's). [`sharpness_limit`] computes it (4.3 at
//!   `sigma_min` = 0.5 px, 7.5 at 0.4 px). Taking, per axis, the brighter of the two neighbours and then the
//!   fainter of the two axes, `n`, a peak of excess `p` is *sharper than the PSF* when
//!   `p - L n > 3 sigma sqrt(1 + L^2)` (the excess over the limit is significant at 3 sigma of the noise).
//!   Using the weaker axis catches single-pixel spikes and also one-pixel-wide cosmic-ray tracks in any
//!   direction (whose neighbours across the track are dark). A sharp single-pixel region is a hot pixel, a sharp
//!   larger one a cosmic-ray hit.
//! - **Saturation**: any pixel at or above the saturation level flags the star (kept, but its centroid and
//!   flux are degraded); saturated peaks are exempt from the sharpness test (their tops are flat).
//! - **Diffuse** (not point-like): after centroiding, a flux larger than `L (peak excess + 3 sigma)` with
//!   `L` = [`diffuse_limit`] of the widest allowed PSF (default sigma 2.5 px, `L` = 41) cannot come from a star;
//!   it is a patch of an extended bright object, or a pedestal the background map does not follow (a roof
//!   edge, a cloud), which would otherwise rank above real stars by its inflated ROI flux. Saturated stars
//!   (flat-topped) are exempt.
//! - **Streaks** (satellites, smear): the elongation `sqrt(l1/l2)` of the region's second moments above a limit
//!   (default 2) flags it, for regions of at least 6 pixels (fewer are too noisy to tell).
//!
//! Caveats: a hot pixel is indistinguishable in one frame from a cosmic ray landing on one pixel: both are
//! called hot pixels. A real star imaged sharper than `sigma_min` is rejected: set `sigma_min` below the
//! sharpest PSF of the camera, or disable the test. Near the frame edge a missing neighbour is ignored.

use super::image::{Frame, Pixel};

/// Why a candidate is not reported as a star.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RejectReason {
    /// A single pixel far sharper than the PSF.
    HotPixel,
    /// A multi-pixel hit sharper than the PSF (cosmic ray, proton).
    CosmicRay,
    /// Fewer crossing pixels than `min_pixels`.
    TooFewPixels,
    /// More crossing pixels than `max_region_px` (moon, planet disc, glare).
    Extended,
    /// Within `min_separation_px` of a brighter star: a fragment of it (or an unresolved neighbour).
    Fragment,
    /// Elongated and `reject_streaks` is set.
    Streak,
    /// The centroid estimator failed (no positive flux in the ROI, or the frame is narrower than 3 pixels).
    CentroidFailed,
    /// Not point-like: the measured flux is too large for the peak (wider than `max_psf_sigma_px`), typically a
    /// patch of a bright extended object or a background pedestal the map does not follow.
    Diffuse,
    /// Measured signal-to-noise ratio below `min_snr` (a noise crossing).
    LowSnr,
    /// On a bad column: at least `bad_line_min_candidates` candidates peak on this column (a hot, noisy or
    /// bright column makes many crossings along it).
    BadColumn,
    /// On a bad row (as [`RejectReason::BadColumn`], along a row).
    BadRow,
}

impl RejectReason {
    /// All reasons, in code order.
    pub const ALL: [RejectReason; RejectReason::COUNT] = [
        RejectReason::HotPixel,
        RejectReason::CosmicRay,
        RejectReason::TooFewPixels,
        RejectReason::Extended,
        RejectReason::Fragment,
        RejectReason::Streak,
        RejectReason::CentroidFailed,
        RejectReason::Diffuse,
        RejectReason::LowSnr,
        RejectReason::BadColumn,
        RejectReason::BadRow,
    ];
    /// Number of reasons.
    pub const COUNT: usize = 11;
    /// Stable short name (`"hot_pixel"`, ...).
    pub fn name(&self) -> &'static str {
        match self {
            RejectReason::HotPixel => "hot_pixel",
            RejectReason::CosmicRay => "cosmic_ray",
            RejectReason::TooFewPixels => "too_few_pixels",
            RejectReason::Extended => "extended",
            RejectReason::Fragment => "fragment",
            RejectReason::Streak => "streak",
            RejectReason::CentroidFailed => "centroid_failed",
            RejectReason::Diffuse => "diffuse",
            RejectReason::LowSnr => "low_snr",
            RejectReason::BadColumn => "bad_column",
            RejectReason::BadRow => "bad_row",
        }
    }
    /// Stable small integer code (index in [`RejectReason::ALL`]).
    pub fn code(&self) -> u8 {
        match self {
            RejectReason::HotPixel => 0,
            RejectReason::CosmicRay => 1,
            RejectReason::TooFewPixels => 2,
            RejectReason::Extended => 3,
            RejectReason::Fragment => 4,
            RejectReason::Streak => 5,
            RejectReason::CentroidFailed => 6,
            RejectReason::Diffuse => 7,
            RejectReason::LowSnr => 8,
            RejectReason::BadColumn => 9,
            RejectReason::BadRow => 10,
        }
    }
}

/// The largest brightest-to-neighbour ratio along one axis of a Gaussian star of width `sigma_min_px`
/// (reached with the star centred on a pixel): `f0 / f1`.
pub fn sharpness_limit(sigma_min_px: f64) -> f64 {
    let z = std::f64::consts::FRAC_1_SQRT_2 / sigma_min_px;
    let f0 = libm::erf(0.5 * z);
    let f1 = 0.5 * (libm::erf(1.5 * z) - f0);
    if f1 > 0.0 { f0 / f1 } else { f64::INFINITY }
}

/// The largest `flux / peak` ratio of a Gaussian star of width `sigma_max_px`: `1 / p`, where `p` is the
/// smallest brightest-pixel fraction (star on a pixel corner), `p = (Phi(1/sigma) - 1/2)^2`.
pub fn diffuse_limit(sigma_max_px: f64) -> f64 {
    let h = 0.5 * libm::erf(std::f64::consts::FRAC_1_SQRT_2 / sigma_max_px);
    1.0 / (h * h)
}

/// True when a star of flux `flux` (DN) and peak excess `peak_excess` (DN) is wider than allowed by `limit`
/// ([`diffuse_limit`]), with a 3-sigma allowance for the peak's noise `sigma`.
pub fn is_diffuse(flux: f64, peak_excess: f64, sigma: f64, limit: f64) -> bool {
    flux > limit * (peak_excess.max(0.0) + 3.0 * sigma)
}

/// True when the peak at `(i, j)` is sharper than any PSF allowed by `limit` ([`sharpness_limit`]), given the
/// background `bg` and the noise `sigma` (DN).
pub fn is_sharper_than_psf<P: Pixel>(
    frame: &Frame<'_, P>,
    i: usize,
    j: usize,
    bg: f64,
    sigma: f64,
    limit: f64,
) -> bool {
    let Some(peak) = frame.get(i, j) else { return false };
    let nb = |di: isize, dj: isize| -> f64 {
        let (ii, jj) = (i as isize + di, j as isize + dj);
        if ii < 0 || jj < 0 {
            return f64::NAN;
        }
        frame.get(ii as usize, jj as usize).filter(|v| v.is_finite()).unwrap_or(f64::NAN)
    };
    // f64::max ignores NaN: a missing neighbour does not count.
    let ax = nb(-1, 0).max(nb(1, 0));
    let ay = nb(0, -1).max(nb(0, 1));
    let n = match (ax.is_nan(), ay.is_nan()) {
        (true, true) => return false,
        (true, false) => ay,
        (false, true) => ax,
        (false, false) => ax.min(ay),
    } - bg;
    let p = peak - bg;
    p - limit * n > 3.0 * sigma * (1.0 + limit * limit).sqrt()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn limits() {
        assert!((sharpness_limit(0.5) - 4.34).abs() < 0.02, "{}", sharpness_limit(0.5));
        assert!((sharpness_limit(0.4) - 7.49).abs() < 0.05, "{}", sharpness_limit(0.4));
        assert!(sharpness_limit(1.0) < sharpness_limit(0.5));
    }

    #[test]
    fn hot_pixel_is_sharp_star_is_not() {
        let (w, h) = (11, 11);
        let mut star = vec![100.0f32; w * h];
        let mut buf = vec![0.0; w * h];
        crate::detect::psf::render_gaussian(&mut buf, w, h, 5.5, 5.5, 0.5, 5000.0, 100.0);
        for k in 0..w * h {
            star[k] = buf[k] as f32;
        }
        let f = Frame::contiguous(&star, w, h).unwrap();
        let l = sharpness_limit(0.4);
        assert!(!is_sharper_than_psf(&f, 5, 5, 100.0, 3.0, l));
        let mut hot = vec![100.0f32; w * h];
        hot[5 * w + 5] = 2000.0;
        let f = Frame::contiguous(&hot, w, h).unwrap();
        assert!(is_sharper_than_psf(&f, 5, 5, 100.0, 3.0, l));
        // A cosmic-ray track along the row: bright left/right neighbours, dark above/below.
        for i in 2..9 {
            hot[5 * w + i] = 2000.0;
        }
        let f = Frame::contiguous(&hot, w, h).unwrap();
        assert!(is_sharper_than_psf(&f, 5, 5, 100.0, 3.0, l));
    }
}
