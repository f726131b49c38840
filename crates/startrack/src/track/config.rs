//! The tracker's settings ([`TrackerConfig`]): one value per knob of the tracking frame and of the state machine,
//! with its default and its allowed range in one place ([`TrackerConfig::validate`]).
//!
//! Pure data: touches nothing.

use crate::detect::DetectConfig;
use crate::error::{Error, Result, require_positive};
use crate::units::DEG;

/// Tracker settings. [`Default`] gives the values documented on each field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// Detector settings for the windows (`roi_px`, estimator, threshold, gain).
    pub detect: DetectConfig,
    /// Faintest catalog star tracked, V magnitude (default 7).
    pub mag_limit_v: f64,
    /// Most stars tracked (windows) per frame, brightest first (default 20).
    pub max_stars: usize,
    /// Fewest matched stars for a valid attitude (default 4).
    pub min_matches: usize,
    /// Window half-size in prediction sigmas (default 5).
    pub window_k_sigma: f64,
    /// Largest window side, px, odd (default 41).
    pub max_window_px: usize,
    /// Centroid sigma assumed in the prediction, px (default 0.1).
    pub centroid_sigma_px: f64,
    /// Position gate in combined sigmas (default 5).
    pub gate_k_sigma: f64,
    /// Smallest position gate, px (default 1.0): absorbs camera-model and catalog errors.
    pub gate_min_px: f64,
    /// Largest flux ratio of a tracked star to its running flux (default 2).
    pub flux_ratio_max: f64,
    /// Largest flux ratio of a new star to the magnitude law of the tracked ones (default 4).
    pub flux_ratio_new: f64,
    /// Largest ratio of a star's measured PSF sigma to the frame median, either way (default 1.6).
    pub psf_ratio_max: f64,
    /// A neighbour at most this much fainter inside a window makes the star ambiguous, mag (default 2.5).
    pub neighbour_delta_mag: f64,
    /// Floor added in quadrature to each centroid sigma for QUEST, px (default 0.02).
    pub sigma_floor_px: f64,
    /// Outlier rejection after QUEST, residual in sigmas (default 5).
    pub outlier_k_sigma: f64,
    /// Largest reduced chi-square of the QUEST residuals (default 25): above it the frame is a residual jump.
    pub max_chi2_reduced: f64,
    /// Frames of coasting before the tracker declares itself lost (default 2).
    pub max_coast_frames: u32,
    /// Rate filter gain beta in (0, 1] (default 0.3).
    pub rate_beta: f64,
    /// Rate sigma assumed after an acquisition, rad/s (default 0.5 deg/s).
    pub initial_rate_sigma_rad_s: f64,
    /// Longest gap between two acquisitions for the rate to be set from their difference, s (default 2).
    pub max_rate_init_gap_s: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig {
            detect: DetectConfig::default(),
            mag_limit_v: 7.0,
            max_stars: 20,
            min_matches: 4,
            window_k_sigma: 5.0,
            max_window_px: 41,
            centroid_sigma_px: 0.1,
            gate_k_sigma: 5.0,
            gate_min_px: 1.0,
            flux_ratio_max: 2.0,
            flux_ratio_new: 4.0,
            psf_ratio_max: 1.6,
            neighbour_delta_mag: 2.5,
            sigma_floor_px: 0.02,
            outlier_k_sigma: 5.0,
            max_chi2_reduced: 25.0,
            max_coast_frames: 2,
            rate_beta: 0.3,
            initial_rate_sigma_rad_s: 0.5 * DEG,
            max_rate_init_gap_s: 2.0,
        }
    }
}

impl TrackerConfig {
    /// Checks every field, naming the first bad one and its allowed range.
    pub fn validate(&self) -> Result<()> {
        self.detect.validate()?;
        crate::error::require_finite("mag_limit_v", self.mag_limit_v)?;
        if !(3..=1000).contains(&self.max_stars) {
            return Err(Error::invalid("max_stars", self.max_stars, "3..=1000"));
        }
        if !(3..=self.max_stars).contains(&self.min_matches) {
            return Err(Error::invalid("min_matches", self.min_matches, "3..=max_stars"));
        }
        require_positive("window_k_sigma", self.window_k_sigma)?;
        if self.max_window_px % 2 == 0 || !(self.detect.roi_px + 2..=1023).contains(&self.max_window_px) {
            return Err(Error::invalid("max_window_px", self.max_window_px, "odd, roi_px + 2 ..= 1023"));
        }
        require_positive("centroid_sigma_px", self.centroid_sigma_px)?;
        require_positive("gate_k_sigma", self.gate_k_sigma)?;
        require_positive("gate_min_px", self.gate_min_px)?;
        for (name, v) in [
            ("flux_ratio_max", self.flux_ratio_max),
            ("flux_ratio_new", self.flux_ratio_new),
            ("psf_ratio_max", self.psf_ratio_max),
        ] {
            if !(v.is_finite() && v > 1.0) {
                return Err(Error::invalid(name, v, "finite and > 1"));
            }
        }
        if !(self.neighbour_delta_mag.is_finite() && self.neighbour_delta_mag >= 0.0) {
            return Err(Error::invalid("neighbour_delta_mag", self.neighbour_delta_mag, "finite and >= 0"));
        }
        require_positive("sigma_floor_px", self.sigma_floor_px)?;
        require_positive("outlier_k_sigma", self.outlier_k_sigma)?;
        require_positive("max_chi2_reduced", self.max_chi2_reduced)?;
        if self.max_coast_frames > 1000 {
            return Err(Error::invalid("max_coast_frames", self.max_coast_frames, "0..=1000"));
        }
        if !(self.rate_beta > 0.0 && self.rate_beta <= 1.0) {
            return Err(Error::invalid("rate_beta", self.rate_beta, "in (0, 1]"));
        }
        require_positive("initial_rate_sigma_rad_s", self.initial_rate_sigma_rad_s)?;
        require_positive("max_rate_init_gap_s", self.max_rate_init_gap_s)?;
        Ok(())
    }
}
