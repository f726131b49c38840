//! Tracking mode (paper Section II, Fig. 4): the autonomous tracker as a state machine over an image sequence.
//!
//! ```text
//!            acquire ok                      enough matches, residual ok
//!   Lost ---------------> Acquired ----------------------------> Tracking <--+
//!    ^  \  acquire fails     |  next frame fails                    |   |     | ok
//!    |   +--> Lost           +--> (reacquire at once)               |   +-----+
//!    |                                                              | too few matches / residual jump
//!    |          still failing after max_coast_frames                v
//!    +-------------------------------------------------------- Coasting (predicted, not valid)
//! ```
//!
//! The tracker composes stages and holds no physics of its own: [`Acquirer`] (lost-in-space, or the
//! [`PriorAcquirer`] stand-in), [`crate::field`] (catalog stars in the field), the detector's windowed mode
//! ([`crate::detect::window`]), QUEST ([`crate::attitude::quest_estimate`]) and the [`RateFilter`].
//!
//! # One tracking frame (Algorithm)
//!
//! 1. **Prediction.** `dt` = time since the last valid attitude `R`; `R_pred = Exp(-omega dt) R` (see
//!    [`rate`]); the catalog stars in the field at `R_pred`, brightest first, `V <= mag_limit_v`.
//! 2. **Windows.** Per star at distance `r` px from the principal point, the prediction sigma is
//!    `s^2 = (F s_cross)^2 + (r s_roll)^2 + s_c^2` with `s_cross^2 = (P_xx + P_yy)/2 + (sv_x^2 + sv_y^2)/2 dt^2`,
//!    `s_roll^2 = P_zz + sv_z^2 dt^2` (`P` the last attitude covariance, `sv` the rate sigma, `F` the focal
//!    length, `s_c` = `centroid_sigma_px`). The window side is `roi_px + 2 ceil(window_k_sigma s)`, odd,
//!    clamped to `[roi_px + 2, max_window_px]`. A star with another catalog star no more than
//!    `neighbour_delta_mag` fainter within its window is skipped (ambiguous); at most `max_stars` windows.
//! 3. **Windowed centroiding**: [`Detector::measure_windows_any`] reads only the windows.
//! 4. **Gates** (a cosmic-ray hit or a neighbour must not be matched): the measured position within
//!    `max(gate_k_sigma sqrt(s^2 + s_meas^2), gate_min_px)` of the prediction; the flux within a factor
//!    `flux_ratio_max` of the star's running flux (tracked stars; stars entering the field: within
//!    `flux_ratio_new` of the magnitude law fitted on the tracked ones); the measured PSF width within a factor
//!    `psf_ratio_max` of the median of the frame's matches; two windows measuring the same spot (within 2 px)
//!    are both dropped.
//! 5. **QUEST** with per-star sigma `hypot(sigma_px, sigma_floor_px) / F`; the worst star beyond
//!    `outlier_k_sigma` is removed and QUEST rerun (while enough stars remain).
//! 6. **Loss rules**: fewer than `min_matches` matches (a lens cap, the sun, a rate change beyond the windows),
//!    or a reduced chi-square `sum (res_i / sigma_i)^2 / (2 n - 3)` above `max_chi2_reduced` (a residual jump),
//!    or matches no better than chance ([`MAX_TRACK_CHANCE_PROBABILITY`]: neighbours in the windows of a dense
//!    field fitting a wrong rotation), or a degenerate geometry -> the frame fails. A failed frame is *coasting* (predicted attitude, not valid)
//!    for up to `max_coast_frames` frames, then *lost*: the acquirer runs on the same frame with the propagated
//!    attitude as its hint. Right after an acquisition a failed frame reacquires at once, and the rate is then
//!    set from the two acquisitions' difference (so a sudden large rate is picked up in two frames).
//! 7. **Rate** update (alpha-beta, [`rate`]); stars entering the field get windows from step 1 on the next
//!    frame, stars leaving are dropped; per-star running flux kept for the flux gate.
//!
//! Every [`TrackOutput`] is labelled ([`TrackState`]); only `Acquired` and `Tracking` carry a valid attitude.
//!
//! Hot path: every buffer lives in the tracker; from the second tracking frame on nothing is allocated per
//! frame (measured by `crates/startrack-alloccheck`), unless the field holds more catalog stars than ever before.
//!
//! # Caveats
//!
//! The attitude is not smoothed (each frame's QUEST estimate is reported). The flux gate needs a few frames of
//! history; on the first tracking frame after an acquisition only the position and shape gates apply. The
//! prediction ignores aberration changes and the camera model's errors (the windows' floor absorbs them).

#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x <= y)` on purpose: it also rejects NaN

pub mod acquire;
pub mod lis;
pub mod rate;

use std::sync::Arc;

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::attitude::{AttitudeEstimate, canonical, quest_estimate, reduced_chi_square};
use crate::camera::Camera;
use crate::catalog::Catalog;
use crate::detect::image::AnyFrame;
use crate::detect::{DetectConfig, Detector, Window, WindowResult, WindowStatus};
use crate::error::{Error, Result, require_positive};
use crate::field::{FieldScratch, FieldStar, stars_in_field_into};
use crate::units::{DEG, angle_between};

pub use acquire::{
    AcquireContext, AcquireFailure, AcquireOutcome, Acquirer, Acquisition, AttitudeHint, PriorAcquirer,
    PriorAcquirerConfig,
};
pub use lis::{AnyAcquirer, LostInSpaceAcquirer};
pub use rate::RateFilter;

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

/// The label of one output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackState {
    /// The attitude comes from a full-frame acquisition on this frame (valid).
    Acquired,
    /// The attitude comes from windowed tracking (valid).
    Tracking,
    /// Tracking failed on this frame; the attitude is the prediction (NOT valid).
    Coasting,
    /// No attitude.
    Lost,
    /// The frame was not used (a repeat of the previous frame, or a time stamp not after the previous frame's):
    /// no attitude, and the tracker's state is what it was before the frame (NOT valid).
    Rejected,
}

impl TrackState {
    /// Stable short name.
    pub fn name(&self) -> &'static str {
        match self {
            TrackState::Acquired => "acquired",
            TrackState::Tracking => "tracking",
            TrackState::Coasting => "coasting",
            TrackState::Lost => "lost",
            TrackState::Rejected => "rejected",
        }
    }

    /// True for the states that carry a valid attitude.
    pub fn is_valid(&self) -> bool {
        matches!(self, TrackState::Acquired | TrackState::Tracking)
    }
}

/// Why tracking failed on a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrackFailure {
    /// Fewer matches than `min_matches`.
    TooFewMatches {
        /// Matches found.
        matched: usize,
    },
    /// The QUEST residuals are inconsistent with the centroid sigmas (reduced chi-square above the limit).
    ResidualJump {
        /// The reduced chi-square.
        chi2_reduced: f64,
    },
    /// The matched stars do not determine an attitude.
    Degenerate,
    /// The acquirer failed too.
    Acquisition(AcquireFailure),
    /// The frame's pixels are those of the previous frame (a stale buffer): it measures nothing new.
    StaleFrame,
    /// The matches are no better than chance: this many windows' gates would hold some star of the field had the
    /// prediction been wrong (gates as wide as the windows of a dense field right after acquisition).
    ChanceMatches {
        /// `P(X >= matched)`, `X ~ Poisson(lambda)` the chance matches (see [`MAX_TRACK_CHANCE_PROBABILITY`]).
        probability: f64,
    },
    /// The time stamp is not after the previous frame's.
    TimeNotIncreasing {
        /// The previous frame's time, s.
        previous_s: f64,
    },
}

/// A tracked frame is valid only when its matches are unlikely by chance: `P(X >= n - 2) <` this, `X ~
/// Binomial(N - 2, p)`: two matches fix a rotation, and each of the other `N - 2` measured windows then holds a star
/// of the field within the fit's largest residual `r` (at least `gate_min_px`) of its prediction with probability
/// `p = min(1, rho pi r^2)` (`rho` the density of the field's catalog stars down to `mag_limit_v +
/// neighbour_delta_mag` over the sensor); `n` the matches. A fit to well-predicted stars has `r` of a pixel or two
/// and passes with any gate (20 of 20 windows right after an acquisition: far below 1e-40); in a dense field whose
/// windows each hold several stars, a handful of neighbours that fit a wrong rotation to a few pixels does not (a
/// 256 px field tracked 1.05 deg off with 4 of 12 windows matched, found by the `track` fuzz target).
pub const MAX_TRACK_CHANCE_PROBABILITY: f64 = 1e-6;

/// `P(X >= k)` for `X ~ Binomial(n, p)` (`p` clamped to [0, 1]; 1 for `k = 0`, 0 for `k > n`), summed from the
/// `k`-th term in log space (no overflow for any `n`).
fn binomial_tail(n: usize, p: f64, k: usize) -> f64 {
    let p = if p.is_nan() { 1.0 } else { p.clamp(0.0, 1.0) };
    if k == 0 {
        return 1.0;
    }
    if k > n || p == 0.0 {
        return 0.0;
    }
    if p == 1.0 {
        return 1.0;
    }
    // ln C(n, k) + k ln p + (n - k) ln (1 - p), then the ratio recurrence of the terms.
    let ln_c: f64 = (0..k).map(|i| ((n - i) as f64).ln() - ((i + 1) as f64).ln()).sum();
    let mut term = (ln_c + k as f64 * p.ln() + (n - k) as f64 * (1.0 - p).ln()).exp();
    let mut sum = 0.0;
    let odds = p / (1.0 - p);
    for j in k..=n {
        sum += term;
        term *= (n - j) as f64 / (j + 1) as f64 * odds;
    }
    sum.min(1.0)
}

impl TrackFailure {
    /// Stable short name.
    pub fn name(&self) -> &'static str {
        match self {
            TrackFailure::TooFewMatches { .. } => "too_few_matches",
            TrackFailure::ResidualJump { .. } => "residual_jump",
            TrackFailure::Degenerate => "degenerate",
            TrackFailure::Acquisition(a) => a.name(),
            TrackFailure::StaleFrame => "stale_frame",
            TrackFailure::ChanceMatches { .. } => "chance_matches",
            TrackFailure::TimeNotIncreasing { .. } => "time_not_increasing",
        }
    }
}

/// One frame's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackOutput {
    /// Frame time, s.
    pub time_s: f64,
    /// The label.
    pub state: TrackState,
    /// The attitude `cam_from_icrs`: measured (`Acquired`, `Tracking`), predicted (`Coasting`), none (`Lost`).
    pub cam_from_icrs: Option<UnitQuaternion<f64>>,
    /// Covariance of the attitude error (camera frame, rad^2): QUEST's for valid outputs, the propagated one
    /// when coasting, NaN when lost.
    pub covariance_cam_rad2: Matrix3<f64>,
    /// Angular rate estimate, rad/s, camera frame (`R(t+dt) = Exp(-omega dt) R(t)`); NaN when lost.
    pub omega_cam_rad_s: Vector3<f64>,
    /// Per-axis 1-sigma of the rate, rad/s; NaN when lost.
    pub omega_sigma_rad_s: Vector3<f64>,
    /// Stars used in the attitude.
    pub n_matched: usize,
    /// Windows read (tracking) or stars detected (acquisition).
    pub n_windows: usize,
    /// RMS angle between observed and predicted directions of the used stars, rad (NaN if none).
    pub rms_residual_rad: f64,
    /// Reduced chi-square of the residuals (NaN if none).
    pub chi2_reduced: f64,
    /// Why this frame did not track (`Coasting`, `Lost`, or an `Acquired` frame after a tracking failure).
    pub failure: Option<TrackFailure>,
}

impl TrackOutput {
    /// True when the attitude is valid (`Acquired` or `Tracking`).
    pub fn is_valid(&self) -> bool {
        self.state.is_valid()
    }
}

/// One star used (or considered) in the last tracking frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedStar {
    /// Index in the catalog.
    pub catalog_index: usize,
    /// HIP number.
    pub hip: u32,
    /// Predicted position, px.
    pub predicted_px: [f64; 2],
    /// Measured position, px (NaN when not measured).
    pub measured_px: [f64; 2],
    /// Prediction sigma, px.
    pub sigma_pred_px: f64,
    /// Window side, px.
    pub window_px: usize,
    /// Measured flux, DN (NaN when not measured).
    pub flux_dn: f64,
    /// Used in the attitude.
    pub matched: bool,
}

#[derive(Debug, Clone, Copy)]
struct Valid {
    cam_from_icrs: UnitQuaternion<f64>,
    covariance: Matrix3<f64>,
    time_s: f64,
    acquired: bool,
}

#[derive(Debug, Clone, Copy)]
struct FluxRecord {
    catalog_index: usize,
    flux_dn: f64,
}

/// The tracker: call [`Tracker::step`] once per frame, in time order.
pub struct Tracker<A: Acquirer> {
    cfg: TrackerConfig,
    catalog: Arc<Catalog>,
    camera: Camera,
    acquirer: A,
    detector: Detector,
    rate: RateFilter,
    valid: Option<Valid>,
    last_time_s: Option<f64>,
    /// [`FRAME_SAMPLE_PX`] pixels of this frame and of the previous one (repeated-frame test).
    sample: Vec<u64>,
    prev_sample: Vec<u64>,
    coast: u32,
    /// The last valid attitude and the rate at that time, kept after a loss to give acquisitions a hint.
    hint_source: Option<(Valid, Vector3<f64>)>,
    // Scratch (reused every frame).
    field_scratch: FieldScratch,
    field: Vec<FieldStar>,
    stars: Vec<TrackedStar>,
    windows: Vec<Window>,
    results: Vec<WindowResult>,
    psf: Vec<f64>,
    meas_sigma: Vec<f64>,
    psf_sigma: Vec<f64>,
    used: Vec<usize>,
    v_cam: Vec<Vector3<f64>>,
    v_icrs: Vec<Vector3<f64>>,
    sigma_rad: Vec<f64>,
    flux: Vec<FluxRecord>,
    flux_next: Vec<FluxRecord>,
    law: Vec<f64>,
}

struct Solved {
    estimate: AttitudeEstimate,
    rms_rad: f64,
    chi2: f64,
}

impl<A: Acquirer> Tracker<A> {
    /// A tracker for `camera` over `catalog`, acquiring with `acquirer`. Errors name a bad setting.
    pub fn new(cfg: TrackerConfig, catalog: Arc<Catalog>, camera: Camera, acquirer: A) -> Result<Self> {
        cfg.validate()?;
        let n = cfg.max_stars;
        Ok(Tracker {
            detector: Detector::new(cfg.detect)?,
            rate: RateFilter::new(cfg.rate_beta, cfg.initial_rate_sigma_rad_s),
            cfg,
            catalog,
            camera,
            acquirer,
            valid: None,
            last_time_s: None,
            sample: Vec::with_capacity(FRAME_SAMPLE_PX),
            prev_sample: Vec::with_capacity(FRAME_SAMPLE_PX),
            coast: 0,
            hint_source: None,
            field_scratch: FieldScratch::default(),
            field: Vec::new(),
            // Every per-star buffer holds at most `max_stars` entries: sized once here, so only the field
            // buffers (catalog-dependent) grow, on the first tracking frames.
            stars: Vec::with_capacity(n),
            windows: Vec::with_capacity(n),
            results: Vec::with_capacity(n),
            psf: Vec::with_capacity(n),
            meas_sigma: Vec::with_capacity(n),
            psf_sigma: Vec::with_capacity(n),
            used: Vec::with_capacity(n),
            v_cam: Vec::with_capacity(n),
            v_icrs: Vec::with_capacity(n),
            sigma_rad: Vec::with_capacity(n),
            flux: Vec::with_capacity(n),
            flux_next: Vec::with_capacity(n),
            law: Vec::with_capacity(n),
        })
    }

    /// The settings.
    pub fn config(&self) -> &TrackerConfig {
        &self.cfg
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The acquirer (e.g. to change a stand-in's prior).
    pub fn acquirer_mut(&mut self) -> &mut A {
        &mut self.acquirer
    }

    /// The stars of the last tracking frame: every window, with prediction, measurement and whether it was used.
    pub fn tracked_stars(&self) -> &[TrackedStar] {
        &self.stars
    }

    /// The windows read in the last tracking frame.
    pub fn windows(&self) -> &[Window] {
        &self.windows
    }

    /// The current rate filter.
    pub fn rate(&self) -> &RateFilter {
        &self.rate
    }

    /// Forgets everything: the next frame is acquired.
    pub fn reset(&mut self) {
        self.valid = None;
        self.last_time_s = None;
        self.coast = 0;
        self.hint_source = None;
        self.rate.reset(self.cfg.initial_rate_sigma_rad_s);
        self.flux.clear();
        self.stars.clear();
        self.windows.clear();
    }

    /// Processes one frame taken at `time_s` (seconds, increasing). Errors (not outcomes): a frame whose size
    /// differs from the camera's, a non-finite time. A time stamp not after the previous frame's, or a frame whose
    /// pixels repeat the previous frame's ([`FRAME_SAMPLE_PX`] pixels on a fixed lattice, compared exactly: a new
    /// exposure's noise changes them; a constant frame is not compared), is the outcome [`TrackState::Rejected`] and leaves the tracker as it was.
    pub fn step(&mut self, frame: &AnyFrame<'_>, time_s: f64) -> Result<TrackOutput> {
        crate::error::require_finite("time_s", time_s)?;
        let (w, h) = frame_size(frame);
        if w != self.camera.width_px() as usize || h != self.camera.height_px() as usize {
            return Err(Error::Shape(format!(
                "frame is {w} x {h} px but the camera is {} x {} px",
                self.camera.width_px(),
                self.camera.height_px()
            )));
        }
        if let Some(t) = self.last_time_s {
            if !(time_s > t) {
                return Ok(rejected(time_s, TrackFailure::TimeNotIncreasing { previous_s: t }));
            }
        }
        sample_frame(frame, &mut self.sample);
        // A constant frame (a lens cap with no noise, a blank buffer) carries nothing to compare: it is processed,
        // and fails as such.
        let constant = self.sample.windows(2).all(|p| p[0] == p[1]);
        let stale = self.last_time_s.is_some() && !constant && self.sample == self.prev_sample;
        std::mem::swap(&mut self.sample, &mut self.prev_sample);
        if stale {
            return Ok(rejected(time_s, TrackFailure::StaleFrame));
        }
        self.last_time_s = Some(time_s);
        let Some(valid) = self.valid else {
            let hint = self.hint_source.map(|(v, omega)| {
                let dt = time_s - v.time_s;
                let q = canonical(UnitQuaternion::from_scaled_axis(-omega * dt) * v.cam_from_icrs);
                let sigma = v.covariance.diagonal().max().max(0.0).sqrt() + self.cfg.initial_rate_sigma_rad_s * dt;
                AttitudeHint { cam_from_icrs: q, sigma_rad: sigma }
            });
            let prev = hint.zip(self.hint_source.map(|(v, _)| Valid { acquired: false, ..v }));
            return Ok(self.acquire(frame, time_s, prev));
        };
        match self.track(frame, time_s, &valid) {
            Ok((pred, solved)) => {
                let dt = time_s - valid.time_s;
                self.rate.update(&pred, &solved.estimate.cam_from_icrs, dt);
                self.update_flux_records();
                self.valid = Some(Valid {
                    cam_from_icrs: solved.estimate.cam_from_icrs,
                    covariance: solved.estimate.covariance_cam_rad2,
                    time_s,
                    acquired: false,
                });
                self.coast = 0;
                Ok(self.output_valid(time_s, TrackState::Tracking, &solved, self.stars.len(), None))
            }
            Err(why) => {
                if !valid.acquired && self.coast < self.cfg.max_coast_frames {
                    self.coast += 1;
                    let (pred, cov) = self.predicted(&valid, time_s);
                    return Ok(TrackOutput {
                        time_s,
                        state: TrackState::Coasting,
                        cam_from_icrs: Some(pred),
                        covariance_cam_rad2: cov,
                        omega_cam_rad_s: self.rate.omega_cam_rad_s(),
                        omega_sigma_rad_s: self.rate.sigma_rad_s(),
                        n_matched: self.stars.iter().filter(|s| s.matched).count(),
                        n_windows: self.stars.len(),
                        rms_residual_rad: f64::NAN,
                        chi2_reduced: f64::NAN,
                        failure: Some(why),
                    });
                }
                let (pred, cov) = self.predicted(&valid, time_s);
                let sigma = cov.diagonal().max().max(0.0).sqrt();
                let hint = AttitudeHint { cam_from_icrs: pred, sigma_rad: sigma };
                let mut out = self.acquire(frame, time_s, Some((hint, valid)));
                if out.failure.is_none() {
                    out.failure = Some(why);
                }
                Ok(out)
            }
        }
    }

    fn predicted(&self, valid: &Valid, time_s: f64) -> (UnitQuaternion<f64>, Matrix3<f64>) {
        let dt = time_s - valid.time_s;
        let q = self.rate.predict(&valid.cam_from_icrs, dt);
        let cov = valid.covariance + Matrix3::from_diagonal(&(self.rate.variance_rad2_s2() * (dt * dt)));
        (q, cov)
    }

    fn output_valid(
        &self,
        time_s: f64,
        state: TrackState,
        s: &Solved,
        n_windows: usize,
        failure: Option<TrackFailure>,
    ) -> TrackOutput {
        TrackOutput {
            time_s,
            state,
            cam_from_icrs: Some(s.estimate.cam_from_icrs),
            covariance_cam_rad2: s.estimate.covariance_cam_rad2,
            omega_cam_rad_s: self.rate.omega_cam_rad_s(),
            omega_sigma_rad_s: self.rate.sigma_rad_s(),
            n_matched: s.estimate.n_stars,
            n_windows,
            rms_residual_rad: s.rms_rad,
            chi2_reduced: s.chi2,
            failure,
        }
    }

    fn acquire(&mut self, frame: &AnyFrame<'_>, time_s: f64, previous: Option<(AttitudeHint, Valid)>) -> TrackOutput {
        let ctx =
            AcquireContext { catalog: &self.catalog, camera: &self.camera, time_s, hint: previous.map(|(h, _)| h) };
        let outcome = self.acquirer.acquire(frame, &ctx);
        self.coast = 0;
        self.stars.clear();
        self.windows.clear();
        match outcome {
            AcquireOutcome::Acquired(a) => {
                let q = canonical(a.estimate.cam_from_icrs);
                match previous {
                    Some((_, v)) if v.acquired && time_s - v.time_s <= self.cfg.max_rate_init_gap_s => {
                        // Two acquisitions in a row: the rate from their difference.
                        let dt = time_s - v.time_s;
                        let s = (2.0 * a.estimate.covariance_cam_rad2.diagonal().max()).max(0.0).sqrt() / dt;
                        self.rate.set_from_difference(&v.cam_from_icrs, &q, dt, s.max(1e-9));
                    }
                    _ => self.rate.reset(self.cfg.initial_rate_sigma_rad_s),
                }
                self.flux.clear();
                self.valid = Some(Valid {
                    cam_from_icrs: q,
                    covariance: a.estimate.covariance_cam_rad2,
                    time_s,
                    acquired: true,
                });
                let chi2 = reduced_chi_square(a.estimate.loss, a.estimate.n_stars);
                let solved = Solved { estimate: a.estimate, rms_rad: a.rms_residual_rad, chi2 };
                let mut out = self.output_valid(time_s, TrackState::Acquired, &solved, 0, None);
                out.cam_from_icrs = Some(q);
                out
            }
            AcquireOutcome::Failed(f) => {
                if let Some(v) = self.valid {
                    self.hint_source = Some((v, self.rate.omega_cam_rad_s()));
                }
                self.valid = None;
                self.rate.reset(self.cfg.initial_rate_sigma_rad_s);
                let nan3 = Vector3::from_element(f64::NAN);
                TrackOutput {
                    time_s,
                    state: TrackState::Lost,
                    cam_from_icrs: None,
                    covariance_cam_rad2: Matrix3::from_element(f64::NAN),
                    omega_cam_rad_s: nan3,
                    omega_sigma_rad_s: nan3,
                    n_matched: 0,
                    n_windows: 0,
                    rms_residual_rad: f64::NAN,
                    chi2_reduced: f64::NAN,
                    failure: Some(TrackFailure::Acquisition(f)),
                }
            }
        }
    }

    /// Expected flux of a star of magnitude `mag` from the tracked population (`None` without history).
    fn flux_law(&self) -> Option<f64> {
        (self.law.len() >= 3).then(|| {
            let n = self.law.len();
            let mut sorted_mid = self.law[n / 2];
            // `law` is sorted by update_flux_records.
            if n % 2 == 0 {
                sorted_mid = 0.5 * (self.law[n / 2 - 1] + self.law[n / 2]);
            }
            sorted_mid
        })
    }

    fn running_flux(&self, catalog_index: usize) -> Option<f64> {
        self.flux.binary_search_by(|r| r.catalog_index.cmp(&catalog_index)).ok().map(|i| self.flux[i].flux_dn)
    }

    fn update_flux_records(&mut self) {
        self.flux_next.clear();
        self.law.clear();
        for s in &self.stars {
            if !s.matched {
                continue;
            }
            let f = match self.running_flux(s.catalog_index) {
                Some(old) => 0.7 * old + 0.3 * s.flux_dn,
                None => s.flux_dn,
            };
            self.flux_next.push(FluxRecord { catalog_index: s.catalog_index, flux_dn: f });
            let mag = f64::from(self.catalog.mag_v()[s.catalog_index]);
            self.law.push(f * 10f64.powf(0.4 * mag));
        }
        self.flux_next.sort_unstable_by_key(|r| r.catalog_index);
        self.law.sort_unstable_by(f64::total_cmp);
        std::mem::swap(&mut self.flux, &mut self.flux_next);
    }

    #[allow(clippy::too_many_lines)]
    fn track(
        &mut self,
        frame: &AnyFrame<'_>,
        time_s: f64,
        valid: &Valid,
    ) -> std::result::Result<(UnitQuaternion<f64>, Solved), TrackFailure> {
        let cfg = self.cfg;
        let dt = time_s - valid.time_s;
        let q_pred = self.rate.predict(&valid.cam_from_icrs, dt);
        let f_px = self.camera.params().focal_length_px;
        let c_px = self.camera.params().principal_point_px;
        let var_rate = self.rate.variance_rad2_s2();
        let p = &valid.covariance;
        let s_cross2 = 0.5 * (p[(0, 0)] + p[(1, 1)]) + 0.5 * (var_rate.x + var_rate.y) * dt * dt;
        let s_roll2 = p[(2, 2)] + var_rate.z * dt * dt;
        self.stars.clear();
        self.windows.clear();
        let neighbour_limit = cfg.mag_limit_v + cfg.neighbour_delta_mag;
        if stars_in_field_into(
            &self.catalog,
            &self.camera,
            &q_pred,
            Some(neighbour_limit),
            &mut self.field_scratch,
            &mut self.field,
        )
        .is_err()
        {
            return Err(TrackFailure::TooFewMatches { matched: 0 });
        }
        // 1-2: predictions and windows.
        let roi = cfg.detect.roi_px;
        for (k, fs) in self.field.iter().enumerate() {
            if self.stars.len() >= cfg.max_stars {
                break;
            }
            if f64::from(fs.mag_v) > cfg.mag_limit_v {
                break; // brightest first: the rest are fainter
            }
            let (dx, dy) = (fs.pixel[0] - c_px[0], fs.pixel[1] - c_px[1]);
            let r2 = dx * dx + dy * dy;
            let s_pred = (f_px * f_px * s_cross2 + r2 * s_roll2 + cfg.centroid_sigma_px * cfg.centroid_sigma_px).sqrt();
            let grow = (cfg.window_k_sigma * s_pred).ceil().min(1e6) as usize;
            let side = (roi + 2 * grow).clamp(roi + 2, cfg.max_window_px) | 1;
            let reach = side as f64 / 2.0 + 1.0;
            let ambiguous = self.field.iter().enumerate().any(|(j, o)| {
                j != k
                    && f64::from(o.mag_v) <= f64::from(fs.mag_v) + cfg.neighbour_delta_mag
                    && (o.pixel[0] - fs.pixel[0]).abs() < reach
                    && (o.pixel[1] - fs.pixel[1]).abs() < reach
            });
            if ambiguous {
                continue;
            }
            let Ok(win) = Window::around(fs.pixel[0], fs.pixel[1], side) else { continue };
            self.windows.push(win);
            self.stars.push(TrackedStar {
                catalog_index: fs.catalog_index,
                hip: fs.hip,
                predicted_px: fs.pixel,
                measured_px: [f64::NAN, f64::NAN],
                sigma_pred_px: s_pred,
                window_px: side,
                flux_dn: f64::NAN,
                matched: false,
            });
        }
        // 3: windowed centroiding.
        self.detector.measure_windows_any(frame, &self.windows, &mut self.results);
        // 4: gates.
        let law = self.flux_law();
        let first_frame = self.flux.is_empty();
        let area_px2 = f64::from(self.camera.width_px()) * f64::from(self.camera.height_px());
        let rho = self.field.len() as f64 / area_px2;
        let mut chance_windows = 0usize;
        self.psf.clear();
        self.meas_sigma.clear();
        self.psf_sigma.clear();
        for k in 0..self.stars.len() {
            self.meas_sigma.push(f64::NAN);
            self.psf_sigma.push(f64::NAN);
            let res = self.results[k];
            let (WindowStatus::Measured, Some(m)) = (res.status, res.star) else { continue };
            let s = &mut self.stars[k];
            s.measured_px = [m.x_px, m.y_px];
            s.flux_dn = m.flux_dn;
            let sm = if m.sigma_px.is_finite() { m.sigma_px } else { 1.0 };
            let gate = (cfg.gate_k_sigma * s.sigma_pred_px.hypot(sm)).max(cfg.gate_min_px);
            chance_windows += 1;
            let (ex, ey) = (m.x_px - s.predicted_px[0], m.y_px - s.predicted_px[1]);
            if !(ex * ex + ey * ey <= gate * gate) {
                continue;
            }
            if !first_frame {
                let reference = match self.flux.binary_search_by(|r| r.catalog_index.cmp(&s.catalog_index)) {
                    Ok(i) => Some((self.flux[i].flux_dn, cfg.flux_ratio_max)),
                    Err(_) => law.map(|l| {
                        (l * 10f64.powf(-0.4 * f64::from(self.catalog.mag_v()[s.catalog_index])), cfg.flux_ratio_new)
                    }),
                };
                if let Some((f_ref, ratio)) = reference {
                    let q = m.flux_dn / f_ref;
                    if !(q <= ratio && q >= 1.0 / ratio) {
                        continue;
                    }
                }
            }
            s.matched = true;
            self.meas_sigma[k] = sm;
            self.psf_sigma[k] = m.psf_sigma_px;
            if m.psf_sigma_px.is_finite() {
                self.psf.push(m.psf_sigma_px);
            }
        }
        // Shape gate against the frame median.
        if self.psf.len() >= 3 {
            self.psf.sort_unstable_by(f64::total_cmp);
            let med = self.psf[self.psf.len() / 2];
            for k in 0..self.stars.len() {
                let ps = self.psf_sigma[k];
                if self.stars[k].matched
                    && ps.is_finite()
                    && !(ps <= med * cfg.psf_ratio_max && ps * cfg.psf_ratio_max >= med)
                {
                    self.stars[k].matched = false;
                }
            }
        }
        // Double matches: two windows on one spot.
        for a in 0..self.stars.len() {
            for b in a + 1..self.stars.len() {
                let (sa, sb) = (&self.stars[a], &self.stars[b]);
                if sa.matched && sb.matched {
                    let (dx, dy) = (sa.measured_px[0] - sb.measured_px[0], sa.measured_px[1] - sb.measured_px[1]);
                    if dx * dx + dy * dy < 4.0 {
                        self.stars[a].matched = false;
                        self.stars[b].matched = false;
                    }
                }
            }
        }
        // 5: QUEST with outlier rejection.
        self.used.clear();
        self.v_cam.clear();
        self.v_icrs.clear();
        self.sigma_rad.clear();
        for k in 0..self.stars.len() {
            let s = &self.stars[k];
            if !s.matched {
                continue;
            }
            let Ok(ray) = self.camera.pixel_to_ray(s.measured_px) else {
                self.stars[k].matched = false;
                continue;
            };
            self.used.push(k);
            self.v_cam.push(ray);
            self.v_icrs.push(self.catalog.v_icrs()[s.catalog_index]);
            self.sigma_rad.push(self.meas_sigma[k].hypot(cfg.sigma_floor_px) / f_px);
        }
        loop {
            let n = self.used.len();
            if n < cfg.min_matches {
                return Err(TrackFailure::TooFewMatches { matched: n });
            }
            let Ok(est) = quest_estimate(&self.v_cam, &self.v_icrs, &self.sigma_rad) else {
                return Err(TrackFailure::Degenerate);
            };
            let (mut worst, mut worst_i, mut chi, mut sum2, mut max_e) = (0.0f64, 0usize, 0.0, 0.0, 0.0f64);
            for i in 0..n {
                let e = angle_between(&self.v_cam[i], &(est.cam_from_icrs * self.v_icrs[i]));
                max_e = max_e.max(e);
                let z = e / self.sigma_rad[i];
                chi += z * z;
                sum2 += e * e;
                if z > worst {
                    worst = z;
                    worst_i = i;
                }
            }
            if worst > cfg.outlier_k_sigma && n > cfg.min_matches {
                let k = self.used[worst_i];
                self.stars[k].matched = false;
                self.used.swap_remove(worst_i);
                self.v_cam.swap_remove(worst_i);
                self.v_icrs.swap_remove(worst_i);
                self.sigma_rad.swap_remove(worst_i);
                continue;
            }
            let chi2 = chi / (2 * n - 3) as f64;
            if !(chi2 <= cfg.max_chi2_reduced) {
                return Err(TrackFailure::ResidualJump { chi2_reduced: chi2 });
            }
            // Chance: two matches fix a rotation; each other measured window must then hold a star of the field
            // within the fit's largest residual of its prediction.
            let r_px = (max_e * f_px).max(cfg.gate_min_px);
            let p_win = (rho * std::f64::consts::PI * r_px * r_px).min(1.0);
            let chance = binomial_tail(chance_windows.saturating_sub(2), p_win, n.saturating_sub(2));
            if !(chance < MAX_TRACK_CHANCE_PROBABILITY) {
                return Err(TrackFailure::ChanceMatches { probability: chance });
            }
            let rms_rad = (sum2 / n as f64).sqrt();
            return Ok((q_pred, Solved { estimate: est, rms_rad, chi2 }));
        }
    }
}

/// Pixels sampled per frame to recognise a repeated frame ([`Tracker::step`]).
pub const FRAME_SAMPLE_PX: usize = 4096;

/// The bit patterns of [`FRAME_SAMPLE_PX`] pixels (all of a smaller frame) at a fixed stride through the frame
/// (a stride coprime-ish to the row length, so the sample covers rows and columns), into `out` (reused).
fn sample_frame(frame: &AnyFrame<'_>, out: &mut Vec<u64>) {
    let (w, h) = frame_size(frame);
    let n = w * h;
    out.clear();
    if n == 0 {
        return;
    }
    let count = n.min(FRAME_SAMPLE_PX);
    let stride = (n / count).max(1) | 1;
    let read = |k: usize| -> u64 {
        let (i, j) = (k % w, k / w);
        match frame {
            AnyFrame::U8(f) => u64::from(f.row(j)[i]),
            AnyFrame::U16(f) => u64::from(f.row(j)[i]),
            AnyFrame::F32(f) => u64::from(f.row(j)[i].to_bits()),
            AnyFrame::F64(f) => f.row(j)[i].to_bits(),
        }
    };
    for m in 0..count {
        out.push(read((m * stride + m / 7) % n));
    }
}

/// The output for a frame that was not used.
fn rejected(time_s: f64, why: TrackFailure) -> TrackOutput {
    TrackOutput {
        time_s,
        state: TrackState::Rejected,
        cam_from_icrs: None,
        covariance_cam_rad2: Matrix3::from_element(f64::NAN),
        omega_cam_rad_s: Vector3::from_element(f64::NAN),
        omega_sigma_rad_s: Vector3::from_element(f64::NAN),
        n_matched: 0,
        n_windows: 0,
        rms_residual_rad: f64::NAN,
        chi2_reduced: f64::NAN,
        failure: Some(why),
    }
}

fn frame_size(frame: &AnyFrame<'_>) -> (usize, usize) {
    match frame {
        AnyFrame::U8(f) => (f.width(), f.height()),
        AnyFrame::U16(f) => (f.width(), f.height()),
        AnyFrame::F32(f) => (f.width(), f.height()),
        AnyFrame::F64(f) => (f.width(), f.height()),
    }
}

#[cfg(test)]
mod chance_tests {
    use super::binomial_tail;

    #[test]
    fn binomial_tail_matches_direct_sums() {
        // P(X >= 2), n = 4, p = 0.5: (6 + 4 + 1) / 16.
        assert!((binomial_tail(4, 0.5, 2) - 11.0 / 16.0).abs() < 1e-15);
        assert!((binomial_tail(20, 0.27, 20) - 0.27f64.powi(20)).abs() < 1e-25);
        assert_eq!(binomial_tail(12, 1.0, 4), 1.0);
        assert_eq!(binomial_tail(12, 0.3, 0), 1.0);
        assert_eq!(binomial_tail(3, 0.3, 4), 0.0);
        assert_eq!(binomial_tail(3, 0.0, 1), 0.0);
        assert!((binomial_tail(1000, 1e-3, 4) - 0.01893).abs() < 1e-4); // ~ Poisson(1) tail
    }
}
