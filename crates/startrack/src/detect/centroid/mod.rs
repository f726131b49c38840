//! Subpixel centroid estimators on a small stamp around one star.
//!
//! Three estimators, each returning the position in the project's pixel convention, the flux and a per-axis
//! 1-sigma position uncertainty (what later weights QUEST):
//! - [`roi`]: the paper's eqs. (9)-(11) exactly (border mean subtracted, first moments over the interior);
//! - [`iwc`]: the iteratively weighted centroid with a Gaussian weight;
//! - [`gauss_fit`]: a pixel-integrated Gaussian fitted by Levenberg-Marquardt with model-based weights (the
//!   maximum-likelihood estimate for Poisson plus Gaussian read noise);
//!
//! plus [`crlb`] (the Cramer-Rao lower bound those estimators are judged against) and [`scurve`] (the
//! pixel-phase bias calibration and its correction, paper Fig. 17).
//!
//! A [`Stamp`] is a borrowed `w x h` block of pixel values (DN, non-finite values allowed and skipped) with the
//! frame coordinates of its top-left corner, so estimators know nothing about frames or pixel types.

pub mod check;
pub mod crlb;
pub mod gauss_fit;
pub mod iwc;
pub mod roi;
pub mod scurve;

/// Largest stamp side the estimators accept, pixels.
pub const MAX_STAMP_PX: usize = 63;

/// A borrowed block of pixel values: pixel `(i, j)` of the stamp is `values[j * w + i]` and spans
/// `[x0 + i, x0 + i + 1] x [y0 + j, y0 + j + 1]` in frame coordinates (its centre at `x0 + i + 0.5`).
#[derive(Debug, Clone, Copy)]
pub struct Stamp<'s> {
    /// Pixel values, DN, row-major, `w * h` of them. NaN/inf are skipped.
    pub values: &'s [f64],
    /// Width, pixels.
    pub w: usize,
    /// Height, pixels.
    pub h: usize,
    /// Frame x coordinate of the stamp's left edge, pixels.
    pub x0: f64,
    /// Frame y coordinate of the stamp's top edge, pixels.
    pub y0: f64,
}

impl Stamp<'_> {
    /// Value of stamp pixel `(i, j)`.
    #[inline]
    pub fn v(&self, i: usize, j: usize) -> f64 {
        self.values[j * self.w + i]
    }
    /// Frame x of the centre of stamp column `i`.
    #[inline]
    pub fn xc(&self, i: usize) -> f64 {
        self.x0 + i as f64 + 0.5
    }
    /// Frame y of the centre of stamp row `j`.
    #[inline]
    pub fn yc(&self, j: usize) -> f64 {
        self.y0 + j as f64 + 0.5
    }
    /// True when the shape is usable: `3 <= w, h <= MAX_STAMP_PX` and enough values.
    pub fn is_valid(&self) -> bool {
        (3..=MAX_STAMP_PX).contains(&self.w)
            && (3..=MAX_STAMP_PX).contains(&self.h)
            && self.values.len() >= self.w * self.h
    }
}

/// What the estimators know about the noise and the background.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    /// Background level under the star, DN (IWC and the fit's start; the ROI method uses its border mean).
    pub background_dn: f64,
    /// Per-pixel noise of the background (read + dark + sky), DN, 1 sigma.
    pub sigma_dn: f64,
    /// Gain, electrons per DN; with it the star's own shot noise enters the weights and uncertainties.
    pub gain_e_per_dn: Option<f64>,
}

impl NoiseModel {
    /// Variance of a pixel whose star signal (above background) is `signal_dn`, DN^2.
    #[inline]
    pub fn variance(&self, signal_dn: f64) -> f64 {
        let shot = match self.gain_e_per_dn {
            Some(g) if signal_dn > 0.0 => signal_dn / g,
            _ => 0.0,
        };
        (self.sigma_dn * self.sigma_dn + shot).max(1e-300)
    }
}

/// The measurement of one star by one estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Centroid {
    /// Position, pixels, project convention.
    pub x_px: f64,
    /// Position, pixels, project convention.
    pub y_px: f64,
    /// Flux above background, DN.
    pub flux_dn: f64,
    /// 1-sigma uncertainty of `x_px`, pixels.
    pub sigma_x_px: f64,
    /// 1-sigma uncertainty of `y_px`, pixels.
    pub sigma_y_px: f64,
    /// PSF width used or found (Gaussian sigma), pixels.
    pub psf_sigma_px: f64,
    /// Background used, DN.
    pub background_dn: f64,
    /// Number of non-finite pixels skipped in the stamp.
    pub n_bad: usize,
    /// False when the chosen estimator failed and a simpler one produced this result.
    pub converged: bool,
}

/// Which centroid estimator to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// The paper's ROI first moments (eqs. 9-11).
    Roi,
    /// Iteratively weighted centroid (Gaussian weight).
    #[default]
    Iwc,
    /// Pixel-integrated Gaussian fit (Levenberg-Marquardt, model-weighted).
    Fit,
}

impl Method {
    /// Parses `"roi" | "iwc" | "fit"`.
    pub fn from_name(name: &str) -> crate::Result<Self> {
        match name {
            "roi" => Ok(Method::Roi),
            "iwc" => Ok(Method::Iwc),
            "fit" => Ok(Method::Fit),
            other => Err(crate::Error::invalid("centroid", other, "one of 'roi', 'iwc', 'fit'")),
        }
    }
    /// The name [`Method::from_name`] accepts.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Roi => "roi",
            Method::Iwc => "iwc",
            Method::Fit => "fit",
        }
    }
}

/// Options shared by the estimators.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CentroidOptions {
    /// Which estimator.
    pub method: Method,
    /// Known PSF width (Gaussian sigma), pixels: the IWC weight width (at least 1 px, see [`iwc`]) and the
    /// fit's fixed width. `None`:
    /// estimated per star from second moments (IWC) or fitted (fit).
    pub psf_sigma_px: Option<f64>,
    /// Fit the background as a free parameter (else it is held at [`NoiseModel::background_dn`]).
    pub fit_background: bool,
}

impl Default for CentroidOptions {
    fn default() -> Self {
        CentroidOptions { method: Method::Iwc, psf_sigma_px: None, fit_background: true }
    }
}

/// PSF width (Gaussian sigma, pixels) from the second moments of the background-subtracted positive pixels
/// about `(cx, cy)`, corrected for the pixel's own `1/12` px^2, clamped to `[0.3, min(w, h) / 3]`.
pub fn moment_sigma(stamp: &Stamp<'_>, background_dn: f64, cx: f64, cy: f64) -> f64 {
    let (mut s, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for j in 0..stamp.h {
        let dy = stamp.yc(j) - cy;
        for i in 0..stamp.w {
            let v = stamp.v(i, j) - background_dn;
            if v.is_finite() && v > 0.0 {
                let dx = stamp.xc(i) - cx;
                s += v;
                sxx += v * dx * dx;
                syy += v * dy * dy;
            }
        }
    }
    let hi = (stamp.w.min(stamp.h) as f64 / 3.0).max(0.3);
    if s <= 0.0 {
        return 1.0f64.clamp(0.3, hi);
    }
    let var = 0.5 * (sxx + syy) / s - 1.0 / 12.0;
    var.max(0.09).sqrt().clamp(0.3, hi)
}

/// Runs the chosen estimator, falling back `fit -> iwc -> roi` when one fails (then `converged` is false).
/// `None` only when even the ROI moments fail (no positive flux).
pub fn measure(stamp: &Stamp<'_>, noise: &NoiseModel, opts: &CentroidOptions) -> Option<Centroid> {
    if !stamp.is_valid() {
        return None;
    }
    let start = roi::centroid(stamp, noise)?;
    match opts.method {
        Method::Roi => Some(start),
        Method::Iwc => {
            let s =
                opts.psf_sigma_px.unwrap_or_else(|| moment_sigma(stamp, noise.background_dn, start.x_px, start.y_px));
            let w = s.max(iwc::MIN_WEIGHT_SIGMA_PX);
            let c = iwc::centroid(stamp, noise, w, Some(s), start.x_px, start.y_px)
                .unwrap_or(Centroid { converged: false, ..start });
            Some(Centroid { psf_sigma_px: s, ..c })
        }
        Method::Fit => {
            let s0 =
                opts.psf_sigma_px.unwrap_or_else(|| moment_sigma(stamp, noise.background_dn, start.x_px, start.y_px));
            let fo = gauss_fit::FitOptions { fixed_sigma_px: opts.psf_sigma_px, fit_background: opts.fit_background };
            // Start from the IWC position (close to the optimum, so few LM iterations), else from the ROI one.
            let pre = iwc::centroid(stamp, noise, s0.max(iwc::MIN_WEIGHT_SIGMA_PX), Some(s0), start.x_px, start.y_px);
            let (x0, y0) = pre.map_or((start.x_px, start.y_px), |c| (c.x_px, c.y_px));
            if let Some(c) = gauss_fit::fit(stamp, noise, &fo, x0, y0, s0, start.flux_dn) {
                return Some(c);
            }
            let fallback = pre.map_or(start, |c| Centroid { psf_sigma_px: s0, ..c });
            Some(Centroid { converged: false, ..fallback })
        }
    }
}
