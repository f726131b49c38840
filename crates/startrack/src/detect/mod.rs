//! Star detection and subpixel centroiding (paper Section IV): frame -> the N brightest stars, brightest first.
//!
//! Algorithm (one [`Detector`] per camera, reused frame after frame; see `docs/detection.md`):
//! 1. **Background and noise** ([`background`]): a sparse sample gives the background (median) and a robust
//!    noise `sigma`, or they are given (dark frame); optionally a local background map for gradients.
//! 2. **Threshold and grouping** ([`label`]): one pass over the frame finds the pixels above
//!    `background + k sigma` and groups 8-connected ones into regions, so each star is one region.
//! 3. **Rejection** ([`reject`]): regions too small or too large, hot pixels and cosmic rays (sharper than the
//!    PSF); saturated and elongated regions are flagged. Candidates are ordered by their summed excess, and a
//!    candidate within `min_separation_px` of a brighter one is a fragment of it.
//! 4. **Centroiding** ([`centroid`]): a `roi_px` square ROI centred on the brightest pixel of each surviving
//!    candidate (shifted inward at the frame edge, flagged) is measured with the chosen estimator (the paper's
//!    ROI moments, IWC, or the Gaussian fit; the background under the star is the median of the ROI border, as
//!    robust as the paper's border mean but not pulled by one bright border pixel), then the stars are sorted by
//!    flux and the `max_stars` brightest returned. A flux too large for the peak is rejected as `Diffuse`.
//!    With the gain given, one PSF width is fitted for the frame on its brightest clean stars first
//!    (`Detector::frame_psf_sigma`), and each star's sigma inflation is the chi-square of the better of its own
//!    width and the frame's (`docs/detection.md`).
//!
//! More stars of the same frame ([`Detector::detect_more_into`], e.g. the image solver's crowded-frame retry) reuse
//! steps 1-2 and every measurement of step 4: a candidate's rejection looks only at the kept candidates before
//! it, so the kept list of a larger `max_stars` starts with the smaller one's, and only the candidates beyond
//! it are measured. The result is exactly that of a detector configured with the larger `max_stars`.
//!
//! [`window`] measures only inside given windows (tracking). [`psf`] holds the pixel-integrated Gaussian used
//! by the fit, the Cramer-Rao bound and the S-curve calibration.
//!
//! Outcomes, not errors: a frame that cannot be used (too small, mostly saturated or non-finite, too many
//! threshold crossings) gives a [`Detections`] whose [`FrameStatus`] says why, in bounded time. Errors are only
//! for invalid configuration ([`DetectConfig::validate`]) and malformed frames ([`image::Frame::new`]).
//!
//! Hot path: after the first frame of a given size, [`Detector::detect_into`] allocates nothing (all buffers
//! are kept in the detector and in the reused [`Detections`]; measured by `crates/startrack-alloccheck`). A
//! frame with more than [`label::RESERVED_RUNS`] threshold runs, and more than any frame before, grows the
//! labeller's buffers once.
//!
//! Caveats: the noise is one number per frame; the sharpness test assumes the PSF is no sharper than
//! `sharp_sigma_min_px`; two stars closer than `min_separation_px` are reported as one.

#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord, clippy::too_many_arguments)]

pub mod background;
pub mod centroid;
pub mod image;
pub mod label;
pub mod psf;
pub mod reject;
pub mod window;

use crate::error::{Error, Result};
use background::Background;
use centroid::{Centroid, CentroidOptions, Method, NoiseModel, Stamp, check};
use image::{AnyFrame, Frame, Pixel};
use label::{Labeler, RegionStats, ScanOutcome};
pub use reject::RejectReason;
pub use window::{Window, WindowResult, WindowStatus};

/// Star flag: at least one pixel at or above the saturation level.
pub const FLAG_SATURATED: u32 = 1;
/// Star flag: elongated region (streak, smear, or a blend of two stars).
pub const FLAG_ELONGATED: u32 = 1 << 1;
/// Star flag: the ROI did not fit centred on the peak at the frame edge and was shifted inward (window mode:
/// the window was cut by the frame edge).
pub const FLAG_EDGE: u32 = 1 << 2;
/// Star flag: non-finite pixels inside the ROI were skipped.
pub const FLAG_BAD_PIXELS: u32 = 1 << 3;
/// Star flag: the chosen estimator failed; a simpler one (IWC or ROI) gave the result.
pub const FLAG_FALLBACK: u32 = 1 << 4;
/// Star flag: pixels of the ROI far above the PSF model (hot pixel, cosmic-ray hit, neighbour) were masked
/// and the star measured again ([`centroid::check`]).
pub const FLAG_REPAIRED: u32 = 1 << 5;
/// Star flag: the stamp still disagrees with the PSF model after the repairs (an outlier remains): treat the
/// position with suspicion (its sigma is inflated by the chi-square).
pub const FLAG_UNRELIABLE: u32 = 1 << 6;

/// Detection settings. [`Default`] gives the values documented on each field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectConfig {
    /// Threshold in noise sigmas above the background (default 5).
    pub k_sigma: f64,
    /// Known per-pixel noise (e.g. from a dark frame), DN; `None` (default): estimated from the frame.
    pub sigma_dn: Option<f64>,
    /// Known background level, DN; `None` (default): estimated from the frame.
    pub background_dn: Option<f64>,
    /// Local background cell size, pixels (>= 8); `None` (default): one global background.
    pub local_background_cell_px: Option<usize>,
    /// Number of stars returned at most (default 100).
    pub max_stars: usize,
    /// Centroid estimator and its options (default IWC, PSF width estimated per star).
    pub centroid: CentroidOptions,
    /// ROI side, pixels, odd, 3..=63 (default 9, as in the paper).
    pub roi_px: usize,
    /// Gain, electrons per DN: adds the star's shot noise to the uncertainties and gives `flux_e`.
    pub gain_e_per_dn: Option<f64>,
    /// Saturation level, DN; `None` (default): the type's maximum (255, 65535; none for floats).
    pub saturation_dn: Option<f64>,
    /// Fewest crossing pixels a star may have (default 1).
    pub min_pixels: usize,
    /// Most crossing pixels a star may have (default 4096); larger regions are `Extended`.
    pub max_region_px: usize,
    /// Cap on threshold runs per frame (default 65536): beyond it the frame is `TooManyCrossings`.
    pub max_runs: usize,
    /// Largest fraction of the frame that may cross the threshold (default 0.05) before the frame is
    /// `TooManyCrossings` (never fewer than `max_region_px` pixels, so one bright star in a tiny frame is fine).
    pub max_crossing_fraction: f64,
    /// Narrowest PSF (Gaussian sigma, px) a star can have; sharper peaks are hot pixels or cosmic rays.
    /// `None` disables the test. Default 0.4.
    pub sharp_sigma_min_px: Option<f64>,
    /// Elongation (`sqrt` of the moment eigenvalue ratio) above which a region is flagged (default 2).
    pub elongation_max: f64,
    /// Reject elongated regions instead of only flagging them (default false).
    pub reject_streaks: bool,
    /// Candidates whose peaks are closer than this to a brighter star's are fragments, px (default 3).
    pub min_separation_px: f64,
    /// Widest PSF (Gaussian sigma, px) a star may have: a measured flux too large for the peak is `Diffuse`
    /// (default 2.5; `None` disables the test).
    pub max_psf_sigma_px: Option<f64>,
    /// Smallest measured signal-to-noise ratio ([`Star::snr`]) of a star (default 5): single-pixel noise
    /// crossings of a 5-sigma threshold measure SNR 1-4 over the ROI, a real star at the threshold about 8.
    pub min_snr: f64,
    /// Outlier threshold of the PSF-model check, in noise sigmas (default 5): ROI pixels more improbable than
    /// this and clearly above the model are masked and the star measured again (`FLAG_REPAIRED`). `None`
    /// disables the repair (the chi-square inflation of the sigma stays).
    pub outlier_k_sigma: Option<f64>,
    /// Systematics floor added in quadrature to every reported centroid sigma, pixels (default
    /// [`DEFAULT_SIGMA_FLOOR_PX`]; calibrated on simulated frames, see `docs/detection.md`).
    pub sigma_floor_px: f64,
    /// Times the threshold is raised (`k_sigma` x1.5 each time) when a scan trips the crossing cap, before
    /// the frame is given up as `TooManyCrossings` (default 3: up to 3.4 `k_sigma`).
    pub threshold_retries: usize,
    /// Candidates peaking on one column (row) that make it a bad column (row): all of them are rejected as
    /// `BadColumn` (`BadRow`) (default 5; `None` disables). Also, a region longer than `4 roi_px` and more
    /// elongated than `elongation_max` is always a `Streak` (a bright column, a satellite trail).
    pub bad_line_min_candidates: Option<usize>,
}

/// Factor applied to `k_sigma` at each threshold retry ([`DetectConfig::threshold_retries`]).
pub const THRESHOLD_RETRY_FACTOR: f64 = 1.5;

/// Brightest kept candidates the frame PSF width is fitted on (`Detector::frame_psf_sigma`).
pub const FRAME_PSF_PROBES: usize = 16;
/// Narrowest fitted width a probe may have, px: cosmic-ray hits and hot-pixel pairs that pass the sharpness test
/// fit 0.4-0.5 px (a camera whose PSF is this sharp keeps each star's own width).
pub const FRAME_PSF_MIN_SIGMA_PX: f64 = 0.55;
/// Most elongated threshold region a probe may have (hit tracks are elongated, stars round).
pub const FRAME_PSF_MAX_ELONGATION: f64 = 1.5;
/// Relative half-width of the cluster of probe widths that must agree, e.g. 0.15: within x/÷ 1.15.
pub const FRAME_PSF_AGREEMENT: f64 = 0.15;
/// Smallest SNR of a star the frame PSF width is fitted on.
pub const FRAME_PSF_MIN_SNR: f64 = 20.0;
/// Fewest such stars for a frame PSF width (fewer: each star's own moment width).
pub const FRAME_PSF_MIN_STARS: usize = 3;

/// Default [`DetectConfig::sigma_floor_px`], pixels.
pub const DEFAULT_SIGMA_FLOOR_PX: f64 = 0.005;

impl Default for DetectConfig {
    fn default() -> Self {
        DetectConfig {
            k_sigma: 5.0,
            sigma_dn: None,
            background_dn: None,
            local_background_cell_px: None,
            max_stars: 100,
            centroid: CentroidOptions::default(),
            roi_px: 9,
            gain_e_per_dn: None,
            saturation_dn: None,
            min_pixels: 1,
            max_region_px: 4096,
            max_runs: 65_536,
            max_crossing_fraction: 0.05,
            sharp_sigma_min_px: Some(0.4),
            elongation_max: 2.0,
            reject_streaks: false,
            min_separation_px: 3.0,
            max_psf_sigma_px: Some(2.5),
            min_snr: 5.0,
            outlier_k_sigma: Some(5.0),
            sigma_floor_px: DEFAULT_SIGMA_FLOOR_PX,
            threshold_retries: 3,
            bad_line_min_candidates: Some(5),
        }
    }
}

fn opt_positive(field: &str, v: Option<f64>) -> Result<()> {
    match v {
        Some(x) if !(x.is_finite() && x > 0.0) => Err(Error::invalid(field, x, "finite and > 0")),
        _ => Ok(()),
    }
}

impl DetectConfig {
    /// Checks every field; the error names the first bad one and its allowed range.
    pub fn validate(&self) -> Result<()> {
        crate::error::require_positive("k_sigma", self.k_sigma)?;
        opt_positive("sigma_dn", self.sigma_dn)?;
        if let Some(b) = self.background_dn {
            crate::error::require_finite("background_dn", b)?;
        }
        if let Some(c) = self.local_background_cell_px {
            if !(8..=1 << 20).contains(&c) {
                return Err(Error::invalid("local_background_cell_px", c, "8..=1048576"));
            }
        }
        if !(1..=1_000_000).contains(&self.max_stars) {
            return Err(Error::invalid("max_stars", self.max_stars, "1..=1000000"));
        }
        if self.roi_px % 2 == 0 || !(3..=centroid::MAX_STAMP_PX).contains(&self.roi_px) {
            return Err(Error::invalid("roi_px", self.roi_px, "odd, 3..=63"));
        }
        opt_positive("psf_sigma_px", self.centroid.psf_sigma_px)?;
        opt_positive("gain_e_per_dn", self.gain_e_per_dn)?;
        if let Some(s) = self.saturation_dn {
            if s.is_nan() {
                return Err(Error::invalid("saturation_dn", s, "a number (may be +inf)"));
            }
        }
        if self.min_pixels < 1 || self.min_pixels > self.max_region_px {
            return Err(Error::invalid("min_pixels", self.min_pixels, "1..=max_region_px"));
        }
        if !(1..=1 << 26).contains(&self.max_runs) {
            return Err(Error::invalid("max_runs", self.max_runs, "1..=67108864"));
        }
        if !(self.max_crossing_fraction > 0.0 && self.max_crossing_fraction <= 1.0) {
            return Err(Error::invalid("max_crossing_fraction", self.max_crossing_fraction, "in (0, 1]"));
        }
        opt_positive("sharp_sigma_min_px", self.sharp_sigma_min_px)?;
        opt_positive("max_psf_sigma_px", self.max_psf_sigma_px)?;
        if !(self.min_snr.is_finite() && self.min_snr >= 0.0) {
            return Err(Error::invalid("min_snr", self.min_snr, "finite and >= 0"));
        }
        if !(self.elongation_max.is_finite() && self.elongation_max >= 1.0) {
            return Err(Error::invalid("elongation_max", self.elongation_max, "finite and >= 1"));
        }
        opt_positive("outlier_k_sigma", self.outlier_k_sigma)?;
        if let Some(m) = self.bad_line_min_candidates {
            if m < 2 {
                return Err(Error::invalid("bad_line_min_candidates", m, ">= 2"));
            }
        }
        if self.threshold_retries > 16 {
            return Err(Error::invalid("threshold_retries", self.threshold_retries, "0..=16"));
        }
        if !(self.sigma_floor_px.is_finite() && self.sigma_floor_px >= 0.0) {
            return Err(Error::invalid("sigma_floor_px", self.sigma_floor_px, "finite and >= 0"));
        }
        if !(self.min_separation_px.is_finite() && self.min_separation_px >= 0.0) {
            return Err(Error::invalid("min_separation_px", self.min_separation_px, "finite and >= 0"));
        }
        Ok(())
    }
}

/// Whether a frame could be used, and if not why.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FrameStatus {
    /// Stars were found.
    #[default]
    Ok,
    /// The frame was usable but holds no star above the threshold.
    NoStars,
    /// The frame has no noise at all (every sampled pixel equal, e.g. all zero) and nothing crossed.
    Blank,
    /// Narrower or lower than 3 pixels.
    TooSmall,
    /// More than half the sampled pixels are saturated.
    Saturated,
    /// More than half the sampled pixels are NaN or infinite.
    NonFinite,
    /// Too many threshold crossings (daylight, lens cap off, stray light): the scan was capped.
    TooManyCrossings,
}

impl FrameStatus {
    /// Stable short name (`"ok"`, `"no_stars"`, ...).
    pub fn name(&self) -> &'static str {
        match self {
            FrameStatus::Ok => "ok",
            FrameStatus::NoStars => "no_stars",
            FrameStatus::Blank => "blank",
            FrameStatus::TooSmall => "too_small",
            FrameStatus::Saturated => "saturated",
            FrameStatus::NonFinite => "non_finite",
            FrameStatus::TooManyCrossings => "too_many_crossings",
        }
    }
    /// True for `Ok` and `NoStars` (the frame was processed).
    pub fn is_usable(&self) -> bool {
        matches!(self, FrameStatus::Ok | FrameStatus::NoStars)
    }
}

/// One detected star.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Star {
    /// Position (column axis), pixels, project convention (top-left pixel centre at 0.5).
    pub x_px: f64,
    /// Position (row axis), pixels.
    pub y_px: f64,
    /// Flux above background, DN.
    pub flux_dn: f64,
    /// Flux in electrons (`flux_dn * gain`); NaN without a gain.
    pub flux_e: f64,
    /// Per-axis 1-sigma position uncertainty `sqrt((sx^2 + sy^2) / 2)`, pixels.
    pub sigma_px: f64,
    /// 1-sigma uncertainty of `x_px`, pixels.
    pub sigma_x_px: f64,
    /// 1-sigma uncertainty of `y_px`, pixels.
    pub sigma_y_px: f64,
    /// Brightest pixel value, DN.
    pub peak_dn: f64,
    /// Background under the star, DN.
    pub background_dn: f64,
    /// Signal-to-noise ratio `flux / sqrt(4 pi s^2 sigma^2 + flux / gain)` (`s` the PSF width, >= 0.5 px).
    pub snr: f64,
    /// PSF width used or fitted (Gaussian sigma), pixels; NaN for the ROI estimator.
    pub psf_sigma_px: f64,
    /// Elongation of the threshold region (1 = round).
    pub elongation: f64,
    /// Number of pixels above the threshold.
    pub npix: u32,
    /// `FLAG_*` bits.
    pub flags: u32,
}

/// A candidate that is not reported as a star.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rejected {
    /// Centre of its brightest pixel (column axis), pixels.
    pub x_px: f64,
    /// Centre of its brightest pixel (row axis), pixels.
    pub y_px: f64,
    /// Brightest pixel value, DN.
    pub peak_dn: f64,
    /// Summed excess over the background of its crossing pixels, DN.
    pub sum_dn: f64,
    /// Number of crossing pixels.
    pub npix: u32,
    /// Why.
    pub reason: RejectReason,
}

/// The result of [`Detector::detect`]: stars brightest first, rejected candidates, and the frame statistics.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Detections {
    /// Whether the frame was usable.
    pub status: FrameStatus,
    /// The stars, brightest (largest `flux_dn`) first, at most `max_stars`.
    pub stars: Vec<Star>,
    /// Rejected candidates, brightest first (at most `4 max_stars + 64` kept; see `rejected_counts`).
    pub rejected: Vec<Rejected>,
    /// Number of rejected candidates per [`RejectReason::code`] (all of them, also those not listed).
    pub rejected_counts: [u32; RejectReason::COUNT],
    /// Background used, DN (the median of the local map in local mode).
    pub background_dn: f64,
    /// Noise used for the threshold, DN (given, or estimated and floored; in local mode the median of the
    /// noise map, which then sets the threshold pixel by pixel).
    pub sigma_dn: f64,
    /// Threshold `background + k sigma`, DN (at the median background in local mode), with the `k` used.
    pub threshold_dn: f64,
    /// The `k` of the threshold used: `k_sigma`, or higher after [`Detections::threshold_retries`] retries.
    pub k_sigma_used: f64,
    /// How many times the threshold was raised because a scan tripped the crossing cap.
    pub threshold_retries: usize,
    /// True when a local background map was used.
    pub local_background: bool,
    /// Number of threshold regions (before rejection).
    pub n_regions: usize,
    /// Number of pixels above the threshold.
    pub n_crossing_px: usize,
    /// Candidates that passed rejection but were not measured (beyond `2 max_stars + 16`, the faintest).
    pub n_unmeasured: usize,
    /// Fraction of the background sample that was NaN/inf.
    pub nonfinite_fraction: f64,
    /// Fraction of the background sample that was saturated.
    pub saturated_fraction: f64,
    /// The frame's PSF width the IWC estimator used for every star, pixels (Gaussian sigma; `None`: each star's
    /// own moment width, or the configured `centroid.psf_sigma_px`). See `Detector::frame_psf_sigma`.
    pub frame_psf_sigma_px: Option<f64>,
}

impl Detections {
    fn reset(&mut self) {
        self.status = FrameStatus::Ok;
        self.stars.clear();
        self.rejected.clear();
        self.rejected_counts = [0; RejectReason::COUNT];
        self.background_dn = f64::NAN;
        self.sigma_dn = f64::NAN;
        self.threshold_dn = f64::NAN;
        self.k_sigma_used = f64::NAN;
        self.threshold_retries = 0;
        self.local_background = false;
        self.n_regions = 0;
        self.n_crossing_px = 0;
        self.n_unmeasured = 0;
        self.nonfinite_fraction = 0.0;
        self.saturated_fraction = 0.0;
        self.frame_psf_sigma_px = None;
    }
}

/// A candidate region after labelling.
#[derive(Debug, Clone, Copy)]
struct Cand {
    idx: u32,
    sum: f64,
}

/// The detector: configuration plus every scratch buffer, reused from frame to frame.
#[derive(Debug, Clone)]
pub struct Detector {
    cfg: DetectConfig,
    bg: Background,
    labeler: Labeler,
    cands: Vec<Cand>,
    kept: Vec<(u32, u32)>,
    stamp: Vec<f64>,
    window_border: Vec<f64>,
    col_counts: Vec<u16>,
    row_counts: Vec<u16>,
    /// The last scan, for [`Detector::detect_more_into`] (`None` after an unusable frame).
    scan: Option<ScanState>,
    /// The measurement of each kept candidate of the last scan, by position in the kept list.
    memo: Vec<Measured>,
    /// The last scan's frame PSF width ([`Detector::frame_psf_sigma`]): `None` not yet estimated.
    frame_psf: Option<Option<f64>>,
}

/// What steps 3-4 need from a scan (steps 1-2), kept for [`Detector::detect_more_into`].
#[derive(Debug, Clone, Copy)]
struct ScanState {
    width: usize,
    height: usize,
    floor: f64,
    sigma: f64,
    local_sigma: bool,
    /// The estimated noise was exactly zero (with no region: a blank frame).
    blank_noise: bool,
    frame_stats: FrameStats,
}

/// The frame statistics of a [`Detections`] (everything but the lists and the per-candidate counts).
#[derive(Debug, Clone, Copy)]
struct FrameStats {
    background_dn: f64,
    sigma_dn: f64,
    threshold_dn: f64,
    k_sigma_used: f64,
    threshold_retries: usize,
    local_background: bool,
    n_regions: usize,
    n_crossing_px: usize,
    nonfinite_fraction: f64,
    saturated_fraction: f64,
}

impl FrameStats {
    fn of(d: &Detections) -> Self {
        FrameStats {
            background_dn: d.background_dn,
            sigma_dn: d.sigma_dn,
            threshold_dn: d.threshold_dn,
            k_sigma_used: d.k_sigma_used,
            threshold_retries: d.threshold_retries,
            local_background: d.local_background,
            n_regions: d.n_regions,
            n_crossing_px: d.n_crossing_px,
            nonfinite_fraction: d.nonfinite_fraction,
            saturated_fraction: d.saturated_fraction,
        }
    }

    fn apply(&self, d: &mut Detections) {
        d.background_dn = self.background_dn;
        d.sigma_dn = self.sigma_dn;
        d.threshold_dn = self.threshold_dn;
        d.k_sigma_used = self.k_sigma_used;
        d.threshold_retries = self.threshold_retries;
        d.local_background = self.local_background;
        d.n_regions = self.n_regions;
        d.n_crossing_px = self.n_crossing_px;
        d.nonfinite_fraction = self.nonfinite_fraction;
        d.saturated_fraction = self.saturated_fraction;
    }
}

/// One kept candidate after step 4.
#[derive(Debug, Clone, Copy)]
enum Measured {
    Star(Star),
    Rejected(RejectReason),
}

/// The width most probes agree on: the largest group within a factor `1 + FRAME_PSF_AGREEMENT` of one of them
/// (ties: the wider, since what contaminates the probes is sharper than stars), and its median; `None` when no
/// group has [`FRAME_PSF_MIN_STARS`]. Sorts `widths`.
fn consistent_width(widths: &mut [f64]) -> Option<f64> {
    widths.sort_unstable_by(f64::total_cmp);
    let f = 1.0 + FRAME_PSF_AGREEMENT;
    let (mut best, mut best_lo, mut best_hi) = (0usize, 0usize, 0usize);
    for &w in widths.iter() {
        let lo = widths.partition_point(|&v| v < w / f);
        let hi = widths.partition_point(|&v| v <= w * f);
        if hi - lo >= best {
            (best, best_lo, best_hi) = (hi - lo, lo, hi);
        }
    }
    if best < FRAME_PSF_MIN_STARS {
        return None;
    }
    let g = &widths[best_lo..best_hi];
    let m = g.len();
    Some(if m % 2 == 1 { g[m / 2] } else { 0.5 * (g[m / 2 - 1] + g[m / 2]) })
}

/// Noise floor applied to an estimated sigma: half a DN on integer frames (quantisation), a tiny relative
/// value on float frames.
fn sigma_floor<P: Pixel>(background: f64) -> f64 {
    if P::IS_INTEGER { 0.5 } else { 1e-9 * background.abs().max(1e-30) }
}

impl Detector {
    /// A detector with validated settings.
    pub fn new(cfg: DetectConfig) -> Result<Self> {
        cfg.validate()?;
        Ok(Detector {
            cfg,
            bg: Background::default(),
            labeler: Labeler::default(),
            cands: Vec::new(),
            kept: Vec::new(),
            stamp: vec![0.0; centroid::MAX_STAMP_PX * centroid::MAX_STAMP_PX],
            // The border of the largest `Window::around` (1024 px) or ROI: windows never grow it.
            window_border: Vec::with_capacity(4 * 1024),
            col_counts: Vec::new(),
            row_counts: Vec::new(),
            scan: None,
            memo: Vec::new(),
            frame_psf: None,
        })
    }

    /// The settings.
    pub fn config(&self) -> &DetectConfig {
        &self.cfg
    }

    fn saturation<P: Pixel>(&self) -> f64 {
        self.cfg.saturation_dn.unwrap_or_else(P::type_saturation)
    }

    /// Detects and measures the stars of `frame` (allocates the result; see [`Detector::detect_into`]).
    pub fn detect<P: Pixel>(&mut self, frame: &Frame<'_, P>) -> Detections {
        let mut out = Detections::default();
        self.detect_into(frame, &mut out);
        out
    }

    /// [`Detector::detect`] on a frame of run-time pixel type.
    pub fn detect_any(&mut self, frame: &AnyFrame<'_>) -> Detections {
        let mut out = Detections::default();
        self.detect_any_into(frame, &mut out);
        out
    }

    /// [`Detector::detect_into`] for a frame whose pixel type is known only at run time (reuses `out`).
    pub fn detect_any_into(&mut self, frame: &AnyFrame<'_>, out: &mut Detections) {
        match frame {
            AnyFrame::U8(f) => self.detect_into(f, out),
            AnyFrame::U16(f) => self.detect_into(f, out),
            AnyFrame::F32(f) => self.detect_into(f, out),
            AnyFrame::F64(f) => self.detect_into(f, out),
        }
    }

    /// Detects into a reused result (no allocation once the buffers have grown to the frame's needs).
    pub fn detect_into<P: Pixel>(&mut self, frame: &Frame<'_, P>, out: &mut Detections) {
        self.scan = None;
        self.memo.clear();
        self.frame_psf = None;
        out.reset();
        let Some(scan) = self.scan_frame(frame, out) else { return };
        self.scan = Some(scan);
        self.select_and_measure(frame, &scan, self.cfg.max_stars, out);
    }

    /// [`Detector::detect_into`] with `max_stars` stars instead of the configured number, on the frame of the last
    /// detection: its background, threshold scan and star measurements are reused, so only candidates it left
    /// unmeasured cost anything. The result is what a detector with `max_stars` set would return. The frame must
    /// be the last one detected (the caller's promise: only its size is checked; a frame of another size, or
    /// no earlier detection, is detected from scratch).
    pub fn detect_more_into<P: Pixel>(&mut self, frame: &Frame<'_, P>, max_stars: usize, out: &mut Detections) {
        let Some(scan) = self.scan.filter(|s| (s.width, s.height) == (frame.width(), frame.height())) else {
            let cfg = self.cfg;
            self.cfg.max_stars = max_stars.max(1);
            self.detect_into(frame, out);
            self.cfg = cfg;
            return;
        };
        out.reset();
        scan.frame_stats.apply(out);
        self.select_and_measure(frame, &scan, max_stars.max(1), out);
    }

    /// [`Detector::detect_more_into`] for a frame whose pixel type is known only at run time.
    pub fn detect_more_any_into(&mut self, frame: &AnyFrame<'_>, max_stars: usize, out: &mut Detections) {
        match frame {
            AnyFrame::U8(f) => self.detect_more_into(f, max_stars, out),
            AnyFrame::U16(f) => self.detect_more_into(f, max_stars, out),
            AnyFrame::F32(f) => self.detect_more_into(f, max_stars, out),
            AnyFrame::F64(f) => self.detect_more_into(f, max_stars, out),
        }
    }

    /// Steps 1-2 of the module docs: background, noise, threshold scan (raised while it trips the crossing cap).
    /// Fills `out`'s frame statistics; `None` (with `out.status` set) for an unusable frame.
    fn scan_frame<P: Pixel>(&mut self, frame: &Frame<'_, P>, out: &mut Detections) -> Option<ScanState> {
        let cfg = self.cfg;
        let (w, h) = (frame.width(), frame.height());
        if w < 3 || h < 3 {
            out.status = FrameStatus::TooSmall;
            return None;
        }
        let sat = self.saturation::<P>();
        // 1. Background and noise.
        let stats = self.bg.estimate(frame, cfg.local_background_cell_px, cfg.background_dn, sat);
        out.nonfinite_fraction = stats.nonfinite_fraction;
        out.saturated_fraction = stats.saturated_fraction;
        out.local_background = self.bg.is_local();
        let level = self.bg.level_dn();
        let floor = sigma_floor::<P>(level);
        let sigma = cfg.sigma_dn.unwrap_or_else(|| stats.sigma_dn.max(floor));
        let local_sigma = self.bg.is_local() && cfg.sigma_dn.is_none();
        out.background_dn = level;
        out.sigma_dn = sigma;
        out.threshold_dn = level + cfg.k_sigma * sigma;
        out.k_sigma_used = cfg.k_sigma;
        if stats.nonfinite_fraction > 0.5 {
            out.status = FrameStatus::NonFinite;
            return None;
        }
        if stats.saturated_fraction > 0.5 {
            out.status = FrameStatus::Saturated;
            return None;
        }
        // 2. Threshold and grouping.
        // A scan that trips the crossing cap is repeated at a higher threshold (a bounded number of times):
        // a noise estimate that is a little low (clipped, quantised or non-Gaussian background) must not
        // discard the frame.
        let mut k = cfg.k_sigma;
        loop {
            let scan = self.labeler.scan(frame, &mut self.bg, k, sigma, local_sigma, floor, sat, cfg.max_runs);
            out.n_crossing_px = self.labeler.crossing_px();
            out.n_regions = self.labeler.regions().len();
            let too_many = scan == ScanOutcome::TooManyRuns
                || (out.n_crossing_px as f64)
                    > (cfg.max_crossing_fraction * (w as f64) * (h as f64)).max(cfg.max_region_px as f64);
            if !too_many {
                break;
            }
            if out.threshold_retries == cfg.threshold_retries {
                out.status = FrameStatus::TooManyCrossings;
                return None;
            }
            out.threshold_retries += 1;
            k *= THRESHOLD_RETRY_FACTOR;
            out.k_sigma_used = k;
            out.threshold_dn = level + k * sigma;
        }
        Some(ScanState {
            width: w,
            height: h,
            floor,
            sigma,
            local_sigma,
            blank_noise: stats.sigma_dn == 0.0,
            frame_stats: FrameStats::of(out),
        })
    }

    /// Steps 3-4 of the module docs on the regions of the last scan: rejection, ordering, centroiding of the
    /// `2 max_stars + 16` brightest kept candidates (reusing [`Detector::memo`]'s measurements), the `max_stars`
    /// brightest returned.
    fn select_and_measure<P: Pixel>(
        &mut self,
        frame: &Frame<'_, P>,
        scan: &ScanState,
        max_stars: usize,
        out: &mut Detections,
    ) {
        let cfg = self.cfg;
        let (w, h) = (frame.width(), frame.height());
        let (floor, sigma, local_sigma) = (scan.floor, scan.sigma, scan.local_sigma);
        let level = self.bg.level_dn();
        // 3. Rejection and ordering.
        let max_listed = 4 * max_stars + 64;
        let sharp_limit = cfg.sharp_sigma_min_px.map(reject::sharpness_limit);
        let diffuse_limit = cfg.max_psf_sigma_px.map(reject::diffuse_limit);
        let n_measure = 2 * max_stars + 16;
        // Capacity bounded by the settings (stars <= measured <= n_measure, rejected <= max_listed), reserved
        // once so later frames never grow these; candidates get the labeller's headroom.
        out.stars.reserve(n_measure);
        out.rejected.reserve(max_listed);
        self.memo.reserve(n_measure);
        self.cands.clear();
        self.cands.reserve(self.labeler.regions().len().max(label::RESERVED_RUNS.min(cfg.max_runs)));
        for (k, r) in self.labeler.regions().iter().enumerate() {
            self.cands.push(Cand { idx: k as u32, sum: r.sum });
        }
        self.cands.sort_unstable_by(|a, b| b.sum.total_cmp(&a.sum).then(a.idx.cmp(&b.idx)));
        self.kept.clear();
        self.kept.reserve(n_measure);
        let sep2 = cfg.min_separation_px * cfg.min_separation_px;
        // Candidates per column and row (bad columns and rows make many along them).
        self.col_counts.clear();
        self.col_counts.resize(w, 0);
        self.row_counts.clear();
        self.row_counts.resize(h, 0);
        if cfg.bad_line_min_candidates.is_some() {
            for r in self.labeler.regions() {
                let (ci, rj) = (r.peak_i as usize, r.peak_j as usize);
                self.col_counts[ci] = self.col_counts[ci].saturating_add(1);
                self.row_counts[rj] = self.row_counts[rj].saturating_add(1);
            }
        }
        let line_min = cfg.bad_line_min_candidates.map_or(usize::MAX, |m| m);
        let streak_len = 4 * cfg.roi_px as u32;
        for c in 0..self.cands.len() {
            let idx = self.cands[c].idx;
            let r = self.labeler.regions()[idx as usize];
            let sig_here = if local_sigma { self.sigma_here(&r, floor) } else { sigma };
            let reason = if self.col_counts[r.peak_i as usize] as usize >= line_min {
                Some(RejectReason::BadColumn)
            } else if self.row_counts[r.peak_j as usize] as usize >= line_min {
                Some(RejectReason::BadRow)
            } else if (r.i_max - r.i_min + 1).max(r.j_max - r.j_min + 1) > streak_len
                && r.elongation() > cfg.elongation_max
            {
                Some(RejectReason::Streak)
            } else {
                self.classify(frame, &r, sig_here, sharp_limit)
            };
            let reason = reason.or_else(|| {
                let (pi, pj) = (r.peak_i as f64, r.peak_j as f64);
                let near = self.kept.iter().any(|&(ki, _)| {
                    let k = &self.labeler.regions()[ki as usize];
                    let (dx, dy) = (k.peak_i as f64 - pi, k.peak_j as f64 - pj);
                    dx * dx + dy * dy < sep2
                });
                near.then_some(RejectReason::Fragment)
            });
            match reason {
                Some(why) => push_rejected(out, &r, why, max_listed),
                None => {
                    if self.kept.len() < n_measure {
                        self.kept.push((idx, r.npix));
                    } else {
                        out.n_unmeasured += 1;
                    }
                }
            }
        }
        // 4. Centroiding. The kept list of a scan starts the same whatever `max_stars` (a candidate's rejection
        // looks only at the kept candidates before it), so measurements are memoised by position in it.
        let noise_base = NoiseModel { background_dn: level, sigma_dn: sigma, gain_e_per_dn: cfg.gain_e_per_dn };
        let frame_psf = match self.frame_psf {
            Some(p) => p,
            None => {
                let p = self.frame_psf_sigma(frame, &noise_base, floor, local_sigma);
                self.frame_psf = Some(p);
                p
            }
        };
        out.frame_psf_sigma_px = frame_psf;
        for k in 0..self.kept.len() {
            let (idx, _) = self.kept[k];
            let r = self.labeler.regions()[idx as usize];
            let measured = match self.memo.get(k) {
                Some(&m) => m,
                None => {
                    let m = self.measure_region(frame, &r, &noise_base, floor, local_sigma, diffuse_limit, frame_psf);
                    self.memo.push(m);
                    m
                }
            };
            match measured {
                Measured::Star(star) => out.stars.push(star),
                Measured::Rejected(why) => push_rejected(out, &r, why, max_listed),
            }
        }
        // Unstable sorts (no allocation), made deterministic by a positional tie-break.
        out.stars.sort_unstable_by(|a, b| {
            b.flux_dn.total_cmp(&a.flux_dn).then(a.y_px.total_cmp(&b.y_px)).then(a.x_px.total_cmp(&b.x_px))
        });
        out.stars.truncate(max_stars);
        out.rejected.sort_unstable_by(|a, b| {
            b.sum_dn.total_cmp(&a.sum_dn).then(a.y_px.total_cmp(&b.y_px)).then(a.x_px.total_cmp(&b.x_px))
        });
        out.status = if out.stars.is_empty() {
            if scan.blank_noise && out.n_regions == 0 { FrameStatus::Blank } else { FrameStatus::NoStars }
        } else {
            FrameStatus::Ok
        };
    }

    /// The frame's PSF width (Gaussian sigma, pixels), for the model check that inflates each star's sigma, when
    /// the gain is given and no width is configured (IWC only): the median of the agreeing group
    /// ([`consistent_width`]) of [`check::fit_width`] over the [`FRAME_PSF_PROBES`] brightest kept candidates
    /// that are unsaturated, round, inside the frame, clean (no pixel repaired), of SNR >= [`FRAME_PSF_MIN_SNR`]
    /// and fit at least [`FRAME_PSF_MIN_SIGMA_PX`]; `None` when fewer than [`FRAME_PSF_MIN_STARS`] agree.
    ///
    /// Why: a faint star's own moment width is widened by its wing noise (1.3-1.5 px for a 1 px PSF at SNR
    /// 10-40); a model that wide misfits the stamp, and the chi-square inflated its sigma ~1.5x (per-star
    /// error / sigma RMS 0.62-0.76 on the hostile simulated frames with the gain; 0.91-1.05 when the better of
    /// the two models sets the inflation). Without the gain the sigma has no shot noise, and that inflation is
    /// what keeps a bright star's sigma from being far too small (no-gain RMS 1.06-1.22 with the frame width,
    /// and real frames then lose matches to the outlier gate), so it is kept.
    fn frame_psf_sigma<P: Pixel>(
        &mut self,
        frame: &Frame<'_, P>,
        noise_base: &NoiseModel,
        floor: f64,
        local_sigma: bool,
    ) -> Option<f64> {
        let cfg = self.cfg;
        if cfg.centroid.method != Method::Iwc || cfg.centroid.psf_sigma_px.is_some() || cfg.gain_e_per_dn.is_none() {
            return None;
        }
        let (w, h) = (frame.width(), frame.height());
        let mut widths = [0.0f64; FRAME_PSF_PROBES];
        let mut n = 0;
        for k in 0..self.kept.len().min(FRAME_PSF_PROBES) {
            let r = self.labeler.regions()[self.kept[k].0 as usize];
            if r.n_sat > 0 || r.elongation() > FRAME_PSF_MAX_ELONGATION {
                continue;
            }
            let (i, j) = (r.peak_i as usize, r.peak_j as usize);
            let roi = Roi::centred(i, j, cfg.roi_px, 0, 0, w, h);
            let sig_here = if local_sigma { self.sigma_here(&r, floor) } else { noise_base.sigma_dn };
            let noise = NoiseModel { background_dn: self.bg.at(i, j), sigma_dn: sig_here, ..*noise_base };
            let Some((c, edge, noise, q)) = self.measure_roi(frame, roi, (i, j), &noise, cfg.outlier_k_sigma, None)
            else {
                continue;
            };
            if edge || q.n_masked > 0 || q.unreliable || !c.converged {
                continue;
            }
            if !(make_star(&c, &noise, r.peak_dn, r.npix, 1.0, 0).snr >= FRAME_PSF_MIN_SNR) {
                continue;
            }
            let st = roi.stamp(&self.stamp);
            if let Some(s) = check::fit_width(&st, &noise, c.x_px, c.y_px, c.psf_sigma_px) {
                if s >= FRAME_PSF_MIN_SIGMA_PX {
                    widths[n] = s;
                    n += 1;
                }
            }
        }
        consistent_width(&mut widths[..n])
    }

    /// Step 4 for one kept candidate: its star, or why it is rejected.
    #[allow(clippy::too_many_arguments)]
    fn measure_region<P: Pixel>(
        &mut self,
        frame: &Frame<'_, P>,
        r: &RegionStats,
        noise_base: &NoiseModel,
        floor: f64,
        local_sigma: bool,
        diffuse_limit: Option<f64>,
        frame_psf: Option<f64>,
    ) -> Measured {
        let cfg = self.cfg;
        let (w, h) = (frame.width(), frame.height());
        let (i, j) = (r.peak_i as usize, r.peak_j as usize);
        let roi = Roi::centred(i, j, cfg.roi_px, 0, 0, w, h);
        let sig_here = if local_sigma { self.sigma_here(r, floor) } else { noise_base.sigma_dn };
        let noise = NoiseModel { background_dn: self.bg.at(i, j), sigma_dn: sig_here, ..*noise_base };
        // Saturated stars are not repaired: their flat tops are not the model, and the estimator's symmetric
        // clipping of them is better than masking their wings (their sigma is inflated by the chi-square).
        let k_out = cfg.outlier_k_sigma.filter(|_| r.n_sat == 0);
        let Some((c, edge, noise, q)) = self.measure_roi(frame, roi, (i, j), &noise, k_out, frame_psf) else {
            return Measured::Rejected(RejectReason::CentroidFailed);
        };
        if let Some(lim) = diffuse_limit.filter(|_| r.n_sat == 0) {
            if reject::is_diffuse(c.flux_dn, r.peak_dn - noise.background_dn, noise.sigma_dn, lim) {
                return Measured::Rejected(RejectReason::Diffuse);
            }
        }
        let elong = r.elongation();
        let mut flags = 0;
        if r.n_sat > 0 {
            flags |= FLAG_SATURATED;
        }
        if elong > cfg.elongation_max && r.npix >= 6 {
            if cfg.reject_streaks {
                return Measured::Rejected(RejectReason::Streak);
            }
            flags |= FLAG_ELONGATED;
        }
        if edge {
            flags |= FLAG_EDGE;
        }
        if q.n_masked > 0 {
            flags |= FLAG_REPAIRED;
        }
        if q.unreliable {
            flags |= FLAG_UNRELIABLE;
        }
        let star = make_star(&c, &noise, r.peak_dn, r.npix, elong, flags);
        if !(star.snr >= cfg.min_snr) {
            return Measured::Rejected(RejectReason::LowSnr);
        }
        Measured::Star(star)
    }

    fn sigma_here(&self, r: &RegionStats, floor: f64) -> f64 {
        self.bg.sigma_at(r.peak_i as usize, r.peak_j as usize).unwrap_or(0.0).max(floor)
    }

    fn classify<P: Pixel>(
        &self,
        frame: &Frame<'_, P>,
        r: &RegionStats,
        sigma: f64,
        sharp_limit: Option<f64>,
    ) -> Option<RejectReason> {
        let cfg = &self.cfg;
        if (r.npix as usize) < cfg.min_pixels {
            return Some(RejectReason::TooFewPixels);
        }
        if r.npix as usize > cfg.max_region_px {
            return Some(RejectReason::Extended);
        }
        if let Some(limit) = sharp_limit {
            let (i, j) = (r.peak_i as usize, r.peak_j as usize);
            if r.n_sat == 0 && reject::is_sharper_than_psf(frame, i, j, self.bg.at(i, j), sigma, limit) {
                return Some(if r.npix == 1 { RejectReason::HotPixel } else { RejectReason::CosmicRay });
            }
        }
        None
    }

    /// Copies the ROI into the stamp buffer and runs the estimator. Returns the centroid and whether the ROI
    /// was shifted from centred.
    /// The background under the star is the median of the ROI border (robust to a pedestal the map does not
    /// follow), unless a background was configured. Returns the centroid, whether the ROI was shifted, and the
    /// noise model used.
    fn measure_roi<P: Pixel>(
        &mut self,
        frame: &Frame<'_, P>,
        roi: Roi,
        peak: (usize, usize),
        noise: &NoiseModel,
        k_out: Option<f64>,
        frame_psf: Option<f64>,
    ) -> Option<(Centroid, bool, NoiseModel, check::Quality)> {
        if roi.w < 3 || roi.h < 3 {
            return None;
        }
        let nbad = roi.copy_from(frame, &mut self.stamp);
        let mut noise = *noise;
        if self.cfg.background_dn.is_none() {
            self.window_border.clear();
            for jj in 0..roi.h {
                for ii in 0..roi.w {
                    let v = self.stamp[jj * roi.w + ii];
                    if (jj == 0 || ii == 0 || jj == roi.h - 1 || ii == roi.w - 1) && v.is_finite() {
                        self.window_border.push(v);
                    }
                }
            }
            if !self.window_border.is_empty() {
                noise.background_dn = background::robust_median_sigma(&mut self.window_border, 0.0).0;
            }
        }
        let protect = (peak.0.checked_sub(roi.x0).filter(|&a| a < roi.w))
            .zip(peak.1.checked_sub(roi.y0).filter(|&b| b < roi.h))
            .map(|(a, b)| b * roi.w + a);
        let (mut c, q) = check::measure_checked(
            &mut self.stamp,
            roi.w,
            roi.h,
            roi.x0 as f64,
            roi.y0 as f64,
            &noise,
            &self.cfg.centroid,
            protect,
            k_out,
        )?;
        c.n_bad = nbad;
        if !(c.flux_dn > 0.0 && c.x_px.is_finite() && c.y_px.is_finite()) {
            return None;
        }
        // The sigma's inflation is the chi-square of the model that explains the stamp best: the star's own
        // width or the frame's (a faint star's own moment width is widened by its wing noise, and a model that
        // wide reads as a misfit; a bright star of real optics can be wider than the frame's).
        let mut chi2_pos = q.chi2_pos;
        if let Some(s) = frame_psf {
            let st = roi.stamp(&self.stamp);
            let alt = check::compare(&st, &noise, &Centroid { psf_sigma_px: s, ..c }, protect, f64::INFINITY).chi2_pos;
            if alt < chi2_pos || (alt.is_finite() && !chi2_pos.is_finite()) {
                chi2_pos = alt;
            }
        }
        c.sigma_x_px = check::honest_sigma(c.sigma_x_px, chi2_pos, self.cfg.sigma_floor_px);
        c.sigma_y_px = check::honest_sigma(c.sigma_y_px, chi2_pos, self.cfg.sigma_floor_px);
        if q.unreliable {
            // The stamp is not one star: its position is known to about the PSF width, not better.
            let s = if c.psf_sigma_px.is_finite() { c.psf_sigma_px.max(1.0) } else { 1.0 };
            c.sigma_x_px = c.sigma_x_px.max(s);
            c.sigma_y_px = c.sigma_y_px.max(s);
        }
        Some((c, roi.shifted, noise, q))
    }
}

fn push_rejected(out: &mut Detections, r: &RegionStats, why: RejectReason, max_listed: usize) {
    out.rejected_counts[why.code() as usize] += 1;
    if out.rejected.len() < max_listed {
        out.rejected.push(Rejected {
            x_px: r.peak_i as f64 + 0.5,
            y_px: r.peak_j as f64 + 0.5,
            peak_dn: r.peak_dn,
            sum_dn: r.sum,
            npix: r.npix,
            reason: why,
        });
    }
}

fn make_star(c: &Centroid, noise: &NoiseModel, peak_dn: f64, npix: u32, elongation: f64, mut flags: u32) -> Star {
    if c.n_bad > 0 {
        flags |= FLAG_BAD_PIXELS;
    }
    if !c.converged {
        flags |= FLAG_FALLBACK;
    }
    let s = if c.psf_sigma_px.is_finite() { c.psf_sigma_px.max(0.5) } else { 1.0 };
    let shot = noise.gain_e_per_dn.map_or(0.0, |g| c.flux_dn.max(0.0) / g);
    let snr = c.flux_dn / (4.0 * std::f64::consts::PI * s * s * noise.sigma_dn * noise.sigma_dn + shot).sqrt();
    Star {
        x_px: c.x_px,
        y_px: c.y_px,
        flux_dn: c.flux_dn,
        flux_e: noise.gain_e_per_dn.map_or(f64::NAN, |g| c.flux_dn * g),
        sigma_px: (0.5 * (c.sigma_x_px * c.sigma_x_px + c.sigma_y_px * c.sigma_y_px)).sqrt(),
        sigma_x_px: c.sigma_x_px,
        sigma_y_px: c.sigma_y_px,
        peak_dn,
        background_dn: c.background_dn,
        snr,
        psf_sigma_px: c.psf_sigma_px,
        elongation,
        npix,
        flags,
    }
}

/// A ROI rectangle in frame pixel indices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Roi {
    pub x0: usize,
    pub y0: usize,
    pub w: usize,
    pub h: usize,
    pub shifted: bool,
}

impl Roi {
    /// Copies the ROI's pixels of `frame` row-major into `out[..w * h]` as `f64` and returns how many are not
    /// finite. `out` must hold at least `w * h` values and the ROI must lie inside the frame.
    /// The ROI's values as a [`Stamp`] (`values` as filled by [`Roi::copy_from`]).
    pub(crate) fn stamp<'v>(&self, values: &'v [f64]) -> Stamp<'v> {
        Stamp { values: &values[..self.w * self.h], w: self.w, h: self.h, x0: self.x0 as f64, y0: self.y0 as f64 }
    }

    pub(crate) fn copy_from<P: Pixel>(&self, frame: &Frame<'_, P>, out: &mut [f64]) -> usize {
        let mut nbad = 0usize;
        for jj in 0..self.h {
            let row = &frame.row(self.y0 + jj)[self.x0..self.x0 + self.w];
            for (o, p) in out[jj * self.w..(jj + 1) * self.w].iter_mut().zip(row) {
                let v = p.to_f64();
                nbad += usize::from(!v.is_finite());
                *o = v;
            }
        }
        nbad
    }

    /// A `size` square centred on pixel `(i, j)`, shifted inward to lie within `[bx0, bx1) x [by0, by1)`
    /// (and shrunk if that box is smaller than `size`).
    pub fn centred(i: usize, j: usize, size: usize, bx0: usize, by0: usize, bx1: usize, by1: usize) -> Roi {
        let half = size / 2;
        let place = |c: usize, lo: usize, hi: usize| -> (usize, usize, bool) {
            let n = size.min(hi - lo);
            let want = c.saturating_sub(half).max(lo);
            let start = want.min(hi - n);
            let shifted = n != size || c < lo + half || start + half != c;
            (start, n, shifted)
        };
        let (x0, w, sx) = place(i, bx0, bx1);
        let (y0, h, sy) = place(j, by0, by1);
        Roi { x0, y0, w, h, shifted: sx || sy }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn consistent_width_takes_the_largest_agreeing_group() {
        // Five stars near 1.0 px, four sharp contaminants near 0.6 px: the stars win.
        let mut w = [0.6, 0.98, 0.62, 1.02, 0.58, 1.0, 0.61, 1.05, 0.97];
        assert!((consistent_width(&mut w).unwrap() - 1.0).abs() < 1e-12);
        // A tie goes to the wider group.
        let mut w = [0.6, 0.61, 0.62, 1.0, 1.01, 1.02];
        assert!((consistent_width(&mut w).unwrap() - 1.01).abs() < 1e-12);
        // Fewer than three agree: none.
        let mut w = [0.6, 1.0, 1.6, 2.5];
        assert_eq!(consistent_width(&mut w), None);
        assert_eq!(consistent_width(&mut []), None);
    }
}
