//! The lost-in-space solve: centroids (and a camera or an FOV estimate) -> identified stars and attitude.
//!
//! # Algorithm
//!
//! 1. **Rays.** With a [`Camera`], each centroid's ray comes from the camera model. With only an FOV estimate
//!    (unknown focal length), a centred pinhole is assumed and rays are computed at the estimated focal length
//!    `F_est`, and at the two ends of the allowed range `[F_lo, F_hi]`.
//! 2. **Patterns, brightest first, breadth first.** Over the `pattern_checking_stars` brightest centroids, 4-star
//!    combinations `(i, j, k, l)` are tried in order of the faintest member `l`, then `k`, `j`, `i`: every pattern
//!    of the `m` brightest centroids comes before any that uses the `m + 1`-th, so a false or missing star costs
//!    only the patterns it is in.
//! 3. **Lookup.** A pattern's five edge ratios ([`super::pattern`]) give an interval per ratio: the value at
//!    `F_est` (and its extremes over `[F_lo, F_hi]`, since ratios depend weakly on `F`) widened by
//!    `pattern_tolerance`. Every hash bin the intervals reach is read; a record is a candidate when its five
//!    stored ratios lie inside the intervals.
//! 4. **Candidate test.** The focal length is estimated from the candidate (`F` scaled by the ratio of the sums of
//!    the image and catalog edges, twice), and must lie in the allowed range (with a camera: the edge sums must
//!    agree to `pattern_tolerance`). QUEST on the four pairs gives an attitude; all four residuals must be below
//!    the match radius (this rejects mirror images and near-misses in ratio space).
//! 5. **Verification against the catalog, at the frame's depth** (`Solver::evidence`). The catalog stars imaged
//!    at that attitude are taken brightest first, skipping any with [`EVIDENCE_PLACE_CAP`] brighter evidence
//!    stars or pattern centroids within [`EVIDENCE_SPREAD_FRAC`] of the frame's side (a cluster or a double star is
//!    one place on the sky, so it cannot hold a solution up alone; a rotation about a cluster that keeps its
//!    members matched is not confirmed by them). The pattern's own stars are never evidence. Each is confirmed by the nearest unused centroid within `r` pixels (`match_radius_frac` of the
//!    frame's larger side) whose brightness rank is compatible with the star's
//!    ([`SolveParams::brightness_rank_factor`]: a planet at the head of the list is not a faint star's image, and
//!    the faint tail of a deep detection list is only compared with faint stars). If the attitude were wrong the
//!    centroids would fall independently of the catalog, so star `j` is confirmed by chance with probability
//!    `q_j = n_j pi r^2 / (W H)` for its `n_j` compatible centroids; `m_J` confirmations among the `J` brightest
//!    evidence stars against the mean `sum q_j` is a Poisson tail. The depth `J` with the strongest evidence is
//!    the frame's own depth, so extra faint centroids or catalog stars deeper than the frame neither help nor
//!    count against; the **false-match probability** is the smallest tail times the number of depths compared.
//!    A candidate is accepted when `P_false * candidates_tried < false_match_threshold` (default 1e-9; see
//!    Caveats), and again after the refinement at the refined attitude.
//! 6. **Robust refinement.** Every centroid is matched to the nearest imaged catalog star (all of them, not only
//!    the evidence stars; every centroid given, up to `max_centroids`) within `r`, then within `max(5 rms, 1.5 px)`.
//!    Each round drops the matches whose residual exceeds `outlier_gate_sigma` times their own sigma times the
//!    robust scale of all normalised residuals (`Solver::gate`; a hot pixel beside a faint star or a false source
//!    on a missing star's place leaves the fit); the focal length (FOV mode) is re-estimated by least squares and
//!    QUEST is solved again on the inliers with `sigma = sigma_px / F`. In FOV mode with at least
//!    [`MIN_MATCHES_FOR_K1`] matches, a second round also fits the radial distortion `k1`
//!    (`x = c + F u (1 + k1 |u|^2)`, `u` normalised) and keeps it only when it at least halves the RMS pixel
//!    residual (a weakly determined `k1` fitted to noise would move `F` and the boresight). The FOV reported is the
//!    angle between the rays of opposite edge midpoints through that model.
//! 7. **Covariance and the last checks.** QUEST's covariance (camera mode) or the rotation block of the joint
//!    (rotation, `F`, `k1`) fit's weighted inverse normal matrix (FOV mode), times `posterior_factor` (the
//!    inliers' variance factor with Student's tail: both ways without sigmas, never below 1 against a prior of
//!    [`SIGMA_PRIOR_DOF`] with them). Then: the fit of the better half must agree with the whole
//!    (`Solver::halves_agree`); a star that alone holds an axis adds its share (`single_star_covariance`); a
//!    1-sigma above `max_sigma_cross_rad` / `max_sigma_roll_rad` is not a solution; the evidence test again at the
//!    refined attitude. Any failure sends the search on to the next candidate.
//!
//! Budget: `should_stop` is called before every pattern (with the number of candidates tried so far); when it
//! returns true the solve ends with [`SolveOutcome::Timeout`]. The closure keeps the core free of clocks, so tests
//! are deterministic; the bindings pass one that reads a clock.
//!
//! # Caveats
//!
//! - In FOV mode the lens is centred, with at most a radial `k1`; other distortion needs a [`Camera`] with its
//!   coefficients.
//! - `P_false` is the probability for one candidate; the solver tests many candidates per frame, so a candidate is
//!   accepted only when `P_false` times the number tried so far is below the threshold (a Bonferroni bound on the
//!   chance of any false solution in the frame). Without that correction a wrong attitude (0.54 deg off, 10
//!   matches, `P_false` = 7e-10 on the 3rd candidate) passed a 1e-9 threshold (test `order_invariance`, frame
//!   seed 5047).

// `!(x > 0.0)` is deliberate: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use super::pattern::{EDGES, bin_of, pattern_geometry};
use super::pattern_index::PatternIndex;
use crate::attitude::pointing::{Pointing, pointing_from_cam_from_icrs};
use crate::attitude::{quest_estimate, variance_factor};
use crate::camera::{Camera, CameraParams, focal_length_px_from_fov};
use crate::catalog::Catalog;
use crate::error::{Error, Result};
use crate::field::FieldStar;
use crate::units::{DEG, angle_between};

/// What is known of the optics.
#[derive(Debug, Clone, Copy)]
pub enum Optics<'a> {
    /// A calibrated camera: focal length, principal point and distortion are known.
    Camera(&'a Camera),
    /// Only the frame size and an estimate of the FOV across its width (a centred pinhole is assumed).
    Fov {
        /// Frame width, pixels.
        width_px: u32,
        /// Frame height, pixels.
        height_px: u32,
        /// Estimated FOV across the width, radians.
        fov_estimate_rad: f64,
        /// Largest error of the estimate, radians (0: the estimate is good to about 1 %).
        fov_max_error_rad: f64,
    },
}

/// Tuning of the solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveParams {
    /// Patterns are formed from this many brightest centroids (4 to 100).
    pub pattern_checking_stars: usize,
    /// Half-width of the accepted interval of each edge ratio (0 to 0.1).
    pub pattern_tolerance: f64,
    /// Match radius as a fraction of the frame's larger side (0 to 0.1).
    pub match_radius_frac: f64,
    /// A candidate is accepted when its false-match probability is below this (0 to 1).
    pub false_match_threshold: f64,
    /// Brightness-rank tolerance of verification: the catalog star of rank `j` (0 = brightest imaged) may only be
    /// confirmed by a centroid of rank `i` with `(j + 1) / a - s <= i < a (j + 1) + s` (`a` this factor,
    /// `s` = [`RANK_SLACK`]), so a source far brighter than any catalog star of the field is never counted as a
    /// faint one and faint extra detections never count against a bright star (1 to 100).
    pub brightness_rank_factor: f64,
    /// A match whose residual exceeds this many sigmas (its own sigma times the fit's robust scale, at least 1) is
    /// dropped from the attitude fit (2 to 100).
    pub outlier_gate_sigma: f64,
    /// At most this many centroids take part in verification and refinement (>= 4).
    pub max_centroids: usize,
    /// Centroid sigma used when none is given, pixels (> 0).
    pub default_sigma_px: f64,
    /// Only catalog stars with `V <= mag_limit_v` are used in verification (infinity: all).
    pub mag_limit_v: f64,
    /// After this many candidates the solve ends with [`SolveOutcome::Timeout`].
    pub max_candidates: usize,
    /// A solution whose reported 1-sigma about a cross-boresight axis exceeds this is not reported (the attitude
    /// is not determined well enough to be called solved; the search goes on), radians (> 0; default 40 arcsec).
    pub max_sigma_cross_rad: f64,
    /// The same for the roll about the boresight, radians (> 0; default 400 arcsec).
    pub max_sigma_roll_rad: f64,
    /// With per-star sigmas given: a refined solution whose residuals are more than this many times what the
    /// sigmas predict (`sqrt(chi2 / nu)`) is not reported, because no attitude fits those stars as measured: the
    /// fit is a compromise with false matches (a rotation about a cluster with outer stars matched wrongly) or the
    /// sigmas are not what the caller says (>= 1; infinity: never; default 3). On the 21 shared real frames the
    /// ratio is 0.6-1.8 with detection's sigmas.
    pub max_residual_ratio: f64,
}

impl Default for SolveParams {
    fn default() -> Self {
        SolveParams {
            pattern_checking_stars: 30,
            pattern_tolerance: 0.005,
            match_radius_frac: 0.01,
            false_match_threshold: 1e-9,
            brightness_rank_factor: 4.0,
            outlier_gate_sigma: 5.0,
            max_centroids: 100,
            default_sigma_px: 0.5,
            mag_limit_v: f64::INFINITY,
            max_candidates: usize::MAX,
            max_sigma_cross_rad: 40.0 * crate::units::ARCSEC,
            max_sigma_roll_rad: 400.0 * crate::units::ARCSEC,
            max_residual_ratio: 3.0,
        }
    }
}

impl SolveParams {
    /// Checks every field, naming the first one out of range.
    pub fn validate(&self) -> Result<()> {
        if !(4..=100).contains(&self.pattern_checking_stars) {
            return Err(Error::invalid("pattern_checking_stars", self.pattern_checking_stars, "between 4 and 100"));
        }
        if !(self.pattern_tolerance > 0.0 && self.pattern_tolerance <= 0.1) {
            return Err(Error::invalid("pattern_tolerance", self.pattern_tolerance, "in (0, 0.1]"));
        }
        if !(self.match_radius_frac > 0.0 && self.match_radius_frac <= 0.1) {
            return Err(Error::invalid("match_radius_frac", self.match_radius_frac, "in (0, 0.1]"));
        }
        if !(self.false_match_threshold > 0.0 && self.false_match_threshold <= 1.0) {
            return Err(Error::invalid("false_match_threshold", self.false_match_threshold, "in (0, 1]"));
        }
        if !(self.brightness_rank_factor >= 1.0 && self.brightness_rank_factor <= 100.0) {
            return Err(Error::invalid("brightness_rank_factor", self.brightness_rank_factor, "in [1, 100]"));
        }
        if !(self.outlier_gate_sigma >= 2.0 && self.outlier_gate_sigma <= 100.0) {
            return Err(Error::invalid("outlier_gate_sigma", self.outlier_gate_sigma, "in [2, 100]"));
        }
        if self.max_centroids < 4 {
            return Err(Error::invalid("max_centroids", self.max_centroids, ">= 4"));
        }
        crate::error::require_positive("default_sigma_px", self.default_sigma_px)?;
        crate::error::require_positive("max_sigma_cross_rad", self.max_sigma_cross_rad)?;
        crate::error::require_positive("max_sigma_roll_rad", self.max_sigma_roll_rad)?;
        if !(self.max_residual_ratio >= 1.0) {
            return Err(Error::invalid("max_residual_ratio", self.max_residual_ratio, ">= 1 (infinity: no limit)"));
        }
        if self.mag_limit_v.is_nan() {
            return Err(Error::invalid("mag_limit_v", self.mag_limit_v, "a number (infinity: no limit)"));
        }
        Ok(())
    }
}

/// One identified star.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchedStar {
    /// Index of the centroid in the input.
    pub centroid_index: usize,
    /// Index of the star in the catalog.
    pub catalog_index: usize,
    /// HIP number.
    pub hip: u32,
    /// The centroid, pixels.
    pub pixel: [f64; 2],
    /// Where the solution images the catalog star, pixels.
    pub predicted_pixel: [f64; 2],
    /// Angle between the centroid's ray and the solution's catalog direction, radians.
    pub residual_rad: f64,
}

/// A solved frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// The attitude `cam_from_icrs`, Hamilton, canonical `w >= 0`.
    pub cam_from_icrs: UnitQuaternion<f64>,
    /// Boresight RA/Dec and roll.
    pub pointing: Pointing,
    /// Covariance of the rotation error in the camera frame (QUEST), rad^2.
    pub covariance_cam_rad2: Matrix3<f64>,
    /// Focal length, pixels (estimated in FOV mode, the camera's otherwise).
    pub focal_length_px: f64,
    /// Whether the focal length was estimated.
    pub focal_length_estimated: bool,
    /// Radial distortion `k1` fitted in FOV mode (normalised coordinates, `u' = u (1 + k1 |u|^2)`); 0 when not
    /// fitted (fewer than [`MIN_MATCHES_FOR_K1`] matches) and with a camera (its own model is used).
    pub distortion_k1: f64,
    /// FOV across the frame's width, radians.
    pub fov_x_rad: f64,
    /// FOV across the frame's height, radians.
    pub fov_y_rad: f64,
    /// 1-sigma uncertainties of the estimated optics (FOV mode), from the final fit; all 0 with a camera.
    pub optics_sigma: OpticsSigma,
    /// The identified stars (centroid order).
    pub matches: Vec<MatchedStar>,
    /// `sqrt(mean(residual^2))` over the matches, radians.
    pub rms_residual_rad: f64,
    /// The false-match probability of the accepted candidate (module docs, step 5).
    pub false_match_probability: f64,
    /// Catalog candidates tested.
    pub candidates_tried: usize,
    /// Image patterns formed.
    pub patterns_tried: usize,
}

/// 1-sigma uncertainties of the optics estimated in FOV mode: the inverse of the Gauss-Newton normal matrix of
/// the final fit in `(w, F, k1)` (`k1` only when kept), scaled by the residual variance per degree of freedom
/// `chi^2 / (2 N - p)` (the centroids' own scatter, so a frame with poor centroids reports a wide FOV), and
/// propagated to the FOVs through the camera model's edge-to-edge angle. Attitude and focal length are fitted
/// jointly, so a field whose stars crowd one side of the frame reports the larger uncertainty it has. All fields
/// are 0 when the camera was given (nothing estimated) and when the fit has no spare degrees of freedom.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OpticsSigma {
    /// Focal length, pixels.
    pub focal_length_px: f64,
    /// Radial distortion `k1` (0 when `k1` was not fitted).
    pub distortion_k1: f64,
    /// FOV across the width, radians.
    pub fov_x_rad: f64,
    /// FOV across the height, radians.
    pub fov_y_rad: f64,
}

/// The result of a solve: failing to identify is an outcome, not an error.
#[derive(Debug, Clone, PartialEq)]
pub enum SolveOutcome {
    /// Identified.
    Solved(Box<Solution>),
    /// Every pattern was tried and none verified.
    NoMatch {
        /// Candidates tested.
        tried: usize,
    },
    /// Fewer than four usable centroids.
    TooFewStars {
        /// Usable centroids given.
        got: usize,
    },
    /// The budget (`should_stop` or `max_candidates`) ran out first.
    Timeout {
        /// Candidates tested.
        tried: usize,
    },
}

/// Calls `visit(c)` for every centroid of the grid (`head`: first centroid per cell, `next`: the next in the
/// same cell) that may lie within one cell of `p`, and for every centroid outside the frame (`outside`).
/// Truncation toward zero: a point left of (or above) the frame looks in the first cells, which still covers
/// everything within one cell of it; a non-finite `p` visits only `outside`.
#[inline]
fn for_near_in(grid: &Grid, head: &[u32], next: &[u32], outside: &[u32], p: [f64; 2], mut visit: impl FnMut(usize)) {
    let cx = p[0] / grid.cell_px;
    let cy = p[1] / grid.cell_px;
    if cx.is_finite() && cy.is_finite() {
        let (cx, cy) = (cx as i64, cy as i64);
        for y in (cy - 1).max(0)..=(cy + 1).min(grid.ny as i64 - 1) {
            for x in (cx - 1).max(0)..=(cx + 1).min(grid.nx as i64 - 1) {
                let mut c = head[y as usize * grid.nx + x as usize];
                while c != u32::MAX {
                    visit(c as usize);
                    c = next[c as usize];
                }
            }
        }
    }
    for &c in outside {
        visit(c as usize);
    }
}

/// `ln P(X >= k)` for `X ~ Poisson(lambda)` (0 for `k = 0`; `-inf` for `lambda = 0 < k`). The tail of a sum of
/// independent rare events with mean `lambda`: an upper bound on the binomial and Poisson-binomial tails of the
/// same mean in the range used here (`lambda < k`), so a false-match probability computed with it is conservative.
pub fn ln_poisson_tail(lambda: f64, k: usize) -> f64 {
    if k == 0 {
        return 0.0;
    }
    if !(lambda > 0.0) {
        return f64::NEG_INFINITY;
    }
    // ln of the first term lambda^k e^-lambda / k!, then the ratio series 1 + lambda/(k+1) + ...
    let mut ln_first = -lambda + k as f64 * lambda.ln();
    for i in 2..=k {
        ln_first -= (i as f64).ln();
    }
    let (mut term, mut sum) = (1.0f64, 1.0f64);
    for i in (k + 1)..(k + 2000) {
        term *= lambda / i as f64;
        sum += term;
        if term < 1e-17 * sum {
            break;
        }
    }
    (ln_first + sum.ln()).min(0.0)
}

/// Radius of the neighbourhood within which verification counts at most [`EVIDENCE_PLACE_CAP`] places, as a fraction
/// of the frame's larger side (module docs, step 5).
pub const EVIDENCE_SPREAD_FRAC: f64 = 0.07;

/// A catalog star takes part in verification only while fewer than this many brighter ones (or pattern
/// centroids) lie within the [`EVIDENCE_SPREAD_FRAC`] neighbourhood: a cluster (the Pleiades) or a double star is
/// one place on the sky, not many independent ones, and cannot hold a solution up alone.
pub const EVIDENCE_PLACE_CAP: usize = 3;

/// Verification stops scanning once the false-match probability is below the threshold times this margin (a
/// margin larger than any number of candidates a solve tries): the outcome is decided, and the probability
/// reported is then an upper bound.
pub const CONCLUSIVE_MARGIN: f64 = 1e-12;

/// Largest `d^T (P + P_h)^-1 d` between the whole refined fit and the fit to its better half (3 degrees of freedom;
/// see `Solver::halves_agree`).
pub const HALVES_CHI2_MAX: f64 = 30.0;

/// Verification orders this many of the brightest imaged stars first (the rest only when the scan reaches them).
const EVIDENCE_HEAD: usize = 24;

/// Additive slack of the brightness-rank window of verification (see [`SolveParams::brightness_rank_factor`]).
pub const RANK_SLACK: usize = 6;

/// Degrees of freedom given to per-star sigmas from the caller when the fit's residuals rescale the covariance
/// (see `posterior_factor`).
pub const SIGMA_PRIOR_DOF: f64 = 10.0;

/// The factor the fit's own residuals put on a covariance (`chi2` over `nu` degrees of freedom): with no per-star
/// sigmas given (the default is a placeholder) the a-posteriori variance factor both ways
/// ([`variance_factor`] without a prior); with sigmas from a noise model, that factor against a prior of
/// [`SIGMA_PRIOR_DOF`], but never below 1. Never shrinking measured sigmas matters because their errors are not
/// uniform: on simulated frames detection's sigmas are right for bright stars and conservative for faint ones, so a
/// fit dominated by faint stars has a chi-square below 1, and shrinking the covariance by it made the bright stars,
/// which carry the attitude, look better than they are (nominal frames: attitude error / sigma RMS 1.35 both ways,
/// 1.07 with the floor; docs/trust.md, section 4).
/// NaN or not positive: 1.
fn posterior_factor(chi2: f64, nu: f64, sigma_given: bool) -> f64 {
    let f =
        if sigma_given { variance_factor(chi2, nu, SIGMA_PRIOR_DOF).max(1.0) } else { variance_factor(chi2, nu, 0.0) };
    if f.is_finite() && f > 0.0 { f } else { 1.0 }
}

/// The two Jacobian rows (x and y pixel) of the FOV-mode model `x = c + F s u`, `u = (vx / vz, vy / vz)`,
/// `s = 1 + k1 |u|^2`, `v -> v + w x v`, in `(w, F, k1)` for a star at `v_cam` (camera frame, unit vector), and the
/// pixel residual of the centroid `xy` (`center` the principal point, pixels). The `k1` column is zero unless
/// `with_k1`.
fn model_rows(
    v: &Vector3<f64>,
    xy: [f64; 2],
    center: [f64; 2],
    f: f64,
    k1: f64,
    with_k1: bool,
) -> ([nalgebra::Vector5<f64>; 2], [f64; 2]) {
    let (iz, ux, uy) = (1.0 / v.z, v.x / v.z, v.y / v.z);
    let rho2 = ux * ux + uy * uy;
    let sc = 1.0 + k1 * rho2;
    // d(pi)/dv = [[1/z, 0, -x/z^2], [0, 1/z, -y/z^2]]; d(w x v)/dw = -[v]x;
    // d(s u)/du = s I + 2 k1 u u^T.
    let d = Matrix3::new(iz, 0.0, -ux * iz, 0.0, iz, -uy * iz, 0.0, 0.0, 0.0);
    let dd = Matrix3::new(
        sc + 2.0 * k1 * ux * ux,
        2.0 * k1 * ux * uy,
        0.0,
        2.0 * k1 * ux * uy,
        sc + 2.0 * k1 * uy * uy,
        0.0,
        0.0,
        0.0,
        0.0,
    );
    let jw = -(dd * d * v.cross_matrix()) * f;
    let (jk_x, jk_y) = if with_k1 { (f * rho2 * ux, f * rho2 * uy) } else { (0.0, 0.0) };
    let rows = [
        nalgebra::Vector5::new(jw[(0, 0)], jw[(0, 1)], jw[(0, 2)], sc * ux, jk_x),
        nalgebra::Vector5::new(jw[(1, 0)], jw[(1, 1)], jw[(1, 2)], sc * uy, jk_y),
    ];
    (rows, [xy[0] - center[0] - f * sc * ux, xy[1] - center[1] - f * sc * uy])
}

/// Largest leverage (eigenvalue of a star's 2 x 2 hat-matrix block) the outlier gate corrects for: a star that
/// alone determines a parameter (leverage 1) has no residual to test, and its deleted residual would be infinite.
pub const MAX_GATE_LEVERAGE: f64 = 0.9;

/// Whether the matches' residuals are what their sigmas predict, within `max_ratio`: `chi2 / nu <= max_ratio^2`
/// with `chi2 = sum (residual / sigma)^2` (residual angle times the focal length `f`, pixels; `sigma_px` indexed by
/// centroid) on `nu = 2 n - fitted` degrees of freedom. Below 1 degree of freedom, or NaN: consistent (nothing to
/// test). With `nu >= 5` a ratio of 3 is beyond chance (`P(chi2_nu / nu > 9) < 1e-7`).
fn residuals_consistent(matches: &[MatchedStar], sigma_px: &[f64], f: f64, fitted: usize, max_ratio: f64) -> bool {
    let nu = (2 * matches.len()).saturating_sub(fitted);
    if nu == 0 {
        return true;
    }
    let chi2: f64 = matches.iter().map(|m| (m.residual_rad * f / sigma_px[m.centroid_index]).powi(2)).sum();
    !(chi2 / nu as f64 > max_ratio * max_ratio)
}

/// A refined solution as its last checks see it (`single_star_covariance`, `Solver::halves_agree`).
#[derive(Clone, Copy)]
struct Refined<'a> {
    catalog: &'a Catalog,
    matches: &'a [MatchedStar],
    q: &'a UnitQuaternion<f64>,
    cov: &'a Matrix3<f64>,
    sigma_px: Option<&'a [f64]>,
    params: &'a SolveParams,
    /// Focal length, pixels.
    f: f64,
}

/// The covariance a solution has if its most influential star were a false match: when leaving one star out
/// grows the variance about some axis more than [`LEVERAGE_RATIO`] times (the roll of a cluster plus one outer
/// star, a field with one star on the far side), the reported covariance gains that star's share,
/// `cov + s (P_-i - P)` (`P` QUEST's information inverse, `P_-i` without star `i`, `s` the posterior scale
/// `tr cov / tr P`); a star without which the attitude is not determined at all makes it infinite. The sigma gate
/// then refuses what rests on one star alone; a solution whose every axis is held by several stars is unchanged.
fn single_star_covariance(r: &Refined<'_>) -> Matrix3<f64> {
    let Refined { catalog, matches, q, cov, sigma_px, params, f } = *r;
    let part = |m: &MatchedStar| -> Matrix3<f64> {
        let b = q * catalog.v_icrs()[m.catalog_index];
        let w = (f / sigma_px.map_or(params.default_sigma_px, |v| v[m.centroid_index])).powi(2);
        (Matrix3::identity() - b * b.transpose()) * w
    };
    let info: Matrix3<f64> = matches.iter().map(part).sum();
    let Some(p) = info.try_inverse() else { return *cov };
    let scale = cov.trace() / p.trace();
    let (mut worst, mut worst_p) = (1.0f64, None);
    for m in matches {
        let Some(p_i) = (info - part(m)).try_inverse().filter(|p_i| p_i.iter().all(|v| v.is_finite())) else {
            return Matrix3::from_element(f64::INFINITY);
        };
        let growth = (0..3).map(|k| p_i[(k, k)] / p[(k, k)]).fold(0.0f64, f64::max);
        if growth > worst {
            worst = growth;
            worst_p = Some(p_i);
        }
    }
    match worst_p {
        Some(p_i) if worst > LEVERAGE_RATIO && scale.is_finite() => cov + (p_i - p) * scale,
        _ => *cov,
    }
}

/// See `single_star_covariance`: a variance that grows more than this when one star is left out (its sigma
/// doubles) makes that star's share part of the reported covariance.
pub const LEVERAGE_RATIO: f64 = 4.0;

/// One match as the outlier gate sees it.
#[derive(Debug, Clone, Copy)]
struct GateRow {
    c: usize,
    rows: [nalgebra::Vector5<f64>; 2],
    e: [f64; 2],
    sigma: f64,
}

/// `sqrt(e^T (I - H)^-1 e) / sigma` for the star's 2 x 2 hat-matrix block `H = w A inv A^T` (`A` its two Jacobian
/// rows, `w = 1 / sigma^2`), the eigenvalues of `H` capped at [`MAX_GATE_LEVERAGE`]; `|e| / sigma` without `inv`.
/// Closed-form 2 x 2 eigen-decomposition (no iteration).
fn deleted_residual(g: &GateRow, inv: Option<&nalgebra::Matrix5<f64>>) -> f64 {
    let [ex, ey] = g.e;
    let Some(inv) = inv else { return ex.hypot(ey) / g.sigma };
    let [ra, rb] = &g.rows;
    let (ia, ib) = (inv * ra, inv * rb);
    let w = 1.0 / (g.sigma * g.sigma);
    let (a, b, c) = (ra.dot(&ia) * w, ra.dot(&ib) * w, rb.dot(&ib) * w);
    let m = 0.5 * (a + c);
    let r = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let q = if m + r <= MAX_GATE_LEVERAGE {
        // Both eigenvalues below the cap: the plain inverse of I - H.
        let det = (1.0 - a) * (1.0 - c) - b * b;
        ((1.0 - c) * ex * ex + 2.0 * b * ex * ey + (1.0 - a) * ey * ey) / det
    } else {
        // The larger eigenvector (b, l1 - a) (or an axis when H is diagonal), the other orthogonal to it.
        let l1 = m + r;
        let (vx, vy) = if b.abs() > 1e-300 { (b, l1 - a) } else if a >= c { (1.0, 0.0) } else { (0.0, 1.0) };
        let n = vx.hypot(vy);
        let (vx, vy) = (vx / n, vy / n);
        let p1 = vx * ex + vy * ey;
        let p2 = -vy * ex + vx * ey;
        p1 * p1 / (1.0 - l1.clamp(0.0, MAX_GATE_LEVERAGE)) + p2 * p2 / (1.0 - (m - r).clamp(0.0, MAX_GATE_LEVERAGE))
    };
    q.max(0.0).sqrt() / g.sigma
}

/// What the refinement fits at the gate's round: the focal length `f` (pixels) and principal point `center`
/// (pixels) of the model, and whether `f` is fitted (FOV mode).
#[derive(Debug, Clone, Copy)]
struct GateFit {
    f: f64,
    center: [f64; 2],
    fit_f: bool,
}

/// The working geometry of the current solve.
#[derive(Debug, Clone, Copy)]
struct Frame {
    width: f64,
    height: f64,
    center: [f64; 2],
    /// Focal range `[lo, hi]` in FOV mode (the camera's focal length twice otherwise).
    f_lo: f64,
    f_hi: f64,
    f_est: f64,
    known: bool,
}

/// Without per-star sigmas, the smallest centroid scatter the outlier gate assumes, pixels (a systematics floor:
/// centroids of real stars are not better than this; see `Solver::gate`).
pub const MIN_GATE_SIGMA_PX: f64 = 0.05;

/// Largest ratio tolerance added for the focal range by the small-angle bound (FOV mode); beyond it the pattern's
/// ratios are computed at both ends of the focal range instead (see `Solver::solve`).
pub const MAX_FOCAL_TOLERANCE: f64 = 0.05;

/// Most bucket look-ups for one pattern: a tolerance box over more keys scans the index's records once instead.
pub const MAX_BUCKET_LOOKUPS: u64 = 1 << 16;

/// At most this many match / fit rounds in the refinement.
pub const MAX_REFINE_ITERATIONS: usize = 30;

/// In FOV mode the radial distortion `k1` is fitted only with at least this many matched stars.
pub const MIN_MATCHES_FOR_K1: usize = 15;

/// Largest `|k1|` the FOV-mode fit accepts (a larger step is clamped to this).
pub const MAX_FITTED_K1: f64 = 0.5;

/// Undistorts normalised coordinates of the radial model `u' = u (1 + k1 |u|^2)` by fixed-point iteration (the
/// model's `|k1| |u|^2` is below a few percent over the fields solved here, so a few rounds reach 1e-12).
#[inline]
fn undistort_k1(ud: [f64; 2], k1: f64) -> [f64; 2] {
    if k1 == 0.0 {
        return ud;
    }
    let mut u = ud;
    for _ in 0..8 {
        let s = 1.0 + k1 * (u[0] * u[0] + u[1] * u[1]);
        u = [ud[0] / s, ud[1] / s];
    }
    u
}

/// Root mean square of a list (NaN when empty).
fn rms_of(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// The ray of a pixel for a centred radial-distortion pinhole (`k1 = 0`: [`pinhole_ray`]).
#[inline]
fn radial_ray(p: [f64; 2], c: [f64; 2], f: f64, k1: f64) -> Vector3<f64> {
    let u = undistort_k1([(p[0] - c[0]) / f, (p[1] - c[1]) / f], k1);
    Vector3::new(u[0], u[1], 1.0).normalize()
}

/// Square cells over the frame, for centroid neighbour queries.
#[derive(Debug, Clone, Copy, Default)]
struct Grid {
    nx: usize,
    ny: usize,
    cell_px: f64,
}

impl Grid {
    #[inline]
    fn cell(&self, x: f64, y: f64) -> Option<usize> {
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        let (cx, cy) = ((x / self.cell_px) as usize, (y / self.cell_px) as usize);
        (cx < self.nx && cy < self.ny).then(|| cy * self.nx + cx)
    }
}

/// A verified candidate.
struct Verified {
    q: UnitQuaternion<f64>,
    f: f64,
    p_false: f64,
    /// Catalog indices of the pattern's stars and the centroids they were paired with (not counted as evidence).
    pattern_cat: [usize; 4],
    pattern_det: [usize; 4],
}

/// The solver: scratch buffers reused across solves (no allocation per solve after warm-up).
#[derive(Debug, Clone, Default)]
pub struct Solver {
    rays: Vec<Vector3<f64>>,
    rays_lo: Vec<Vector3<f64>>,
    rays_hi: Vec<Vector3<f64>>,
    field: Vec<FieldStar>,
    /// Per centroid: the field star it is matched to (or usize::MAX).
    match_of: Vec<usize>,
    /// Per centroid: the catalog index of its match (or usize::MAX), this and the previous iteration.
    match_cat: Vec<usize>,
    prev_match: Vec<usize>,
    /// Per field star: the squared distance to and index of its nearest centroid.
    nearest_c: Vec<(f64, usize)>,
    /// Per centroid: the squared distance to and index of its nearest field star.
    nearest_s: Vec<(f64, usize)>,
    /// Per centroid: the squared distance to its second-nearest field star.
    second_s: Vec<f64>,
    /// Catalog stars in the current field cone.
    cone_all: Vec<usize>,
    /// The centroid grid: cell geometry, first centroid per cell, next centroid in the same cell, and the
    /// centroids outside the frame (visited by every query).
    grid: Grid,
    cell_head: Vec<u32>,
    cell_next: Vec<u32>,
    outside: Vec<u32>,
    /// Residuals, pixels.
    resid: Vec<f64>,
    /// Record ranges of the buckets one pattern reaches.
    ranges: Vec<(u32, u32)>,
    obs: Vec<Vector3<f64>>,
    refv: Vec<Vector3<f64>>,
    sig: Vec<f64>,
    /// Per centroid: already confirmed a catalog star (verification).
    used: Vec<bool>,
    /// Pixels of the places already counted by verification.
    slotted: Vec<[f64; 2]>,
    /// Per centroid: normalised residual of its match (refinement gating).
    z: Vec<f64>,
    /// Per match of the current gate: its centroid, Jacobian rows, residual and sigma (`Solver::gate`).
    gate_rows: Vec<GateRow>,
    /// Per entry of `gate_rows`: its normalised deleted residual.
    gate_z: Vec<f64>,
    /// Radial distortion used by [`Solver::project`] in FOV mode (0 outside the refinement).
    k1: f64,
}

fn pinhole_ray(p: [f64; 2], c: [f64; 2], f: f64) -> Vector3<f64> {
    Vector3::new(p[0] - c[0], p[1] - c[1], f).normalize()
}

/// Sum of the six chords of a pattern of unit vectors (its scale; chords rather than angles: no `atan2`, and the
/// focal length it gives is refined by least squares afterwards).
fn edge_sum(v: &[Vector3<f64>; 4]) -> f64 {
    EDGES.iter().map(|&(i, j)| (v[i] - v[j]).norm()).sum()
}

impl Solver {
    /// Writes into `self.ranges` the record ranges of every bucket the bin box `b_lo..=b_hi` reaches, in odometer
    /// order, and returns how many (the bucket offsets are read first, all together, so that their cache misses
    /// overlap; the caller then scans the records). A box over more keys than [`MAX_BUCKET_LOOKUPS`] or the
    /// index's bucket count (up to 50^5 keys for the widest tolerance and focal range) gives one range over every
    /// record instead: the caller's ratio filter then finds the same candidates in bounded time and memory.
    fn bucket_ranges(&mut self, index: &PatternIndex, b_lo: &[u32; 5], b_hi: &[u32; 5]) -> usize {
        let n_keys: u64 = (0..5).map(|q| u64::from(b_hi[q].saturating_sub(b_lo[q])) + 1).product();
        if n_keys > (index.n_buckets() as u64).min(MAX_BUCKET_LOOKUPS) {
            self.ranges.clear();
            self.ranges.push((0, index.len() as u32));
            return 1;
        }
        let mut n_ranges = 0usize;
        let mut key = *b_lo;
        loop {
            if n_ranges == self.ranges.len() {
                self.ranges.push((0, 0));
            }
            self.ranges[n_ranges] = index.bucket_range(&key);
            n_ranges += 1;
            let mut d = 0;
            loop {
                if d == 5 {
                    return n_ranges;
                }
                if key[d] < b_hi[d] {
                    key[d] += 1;
                    break;
                }
                key[d] = b_lo[d];
                d += 1;
            }
        }
    }

    /// A solver with empty scratch buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Identifies the stars of a frame and estimates its attitude (module docs).
    ///
    /// `xy_px`: centroids `(x, y)`, pixels, brightest first. `sigma_px`: optional per-centroid 1-sigma error,
    /// pixels (else `params.default_sigma_px`). `should_stop(candidates_tried)` is called before each pattern.
    ///
    /// Errors ([`Error::InvalidParameter`] / [`Error::Shape`]): a non-finite centroid, a sigma array of the wrong
    /// length or a non-positive sigma, an FOV outside 2-60 deg or an error not below the estimate, a zero frame
    /// size, parameters out of range, an index built from another catalog.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        catalog: &Catalog,
        index: &PatternIndex,
        xy_px: &[[f64; 2]],
        sigma_px: Option<&[f64]>,
        optics: Optics<'_>,
        params: &SolveParams,
        should_stop: &mut dyn FnMut(usize) -> bool,
    ) -> Result<SolveOutcome> {
        params.validate()?;
        if index.catalog_checksum() != catalog.params().payload_checksum {
            return Err(Error::invalid("index", "built from another catalog", "an index built from this catalog"));
        }
        for (i, p) in xy_px.iter().enumerate() {
            if !(p[0].is_finite() && p[1].is_finite()) {
                return Err(Error::invalid(format!("xy_px[{i}]"), format!("({}, {})", p[0], p[1]), "finite"));
            }
        }
        if let Some(s) = sigma_px {
            if s.len() != xy_px.len() {
                return Err(Error::Shape(format!("sigma_px has {} values for {} centroids", s.len(), xy_px.len())));
            }
            for (i, &v) in s.iter().enumerate() {
                crate::error::require_positive(&format!("sigma_px[{i}]"), v)?;
            }
        }
        let frame = match optics {
            Optics::Camera(cam) => {
                let f = cam.params().focal_length_px;
                Frame {
                    width: f64::from(cam.width_px()),
                    height: f64::from(cam.height_px()),
                    center: cam.params().principal_point_px,
                    f_lo: f,
                    f_hi: f,
                    f_est: f,
                    known: true,
                }
            }
            Optics::Fov { width_px, height_px, fov_estimate_rad, fov_max_error_rad } => {
                if width_px == 0 || height_px == 0 {
                    return Err(Error::invalid("image size", format!("{width_px} x {height_px}"), "> 0 pixels"));
                }
                let lo = super::pattern_index::FOV_MIN_SUPPORTED_RAD;
                let hi = super::pattern_index::FOV_MAX_SUPPORTED_RAD;
                if !(fov_estimate_rad.is_finite() && (lo..=hi).contains(&fov_estimate_rad)) {
                    return Err(Error::invalid("fov_estimate_deg", fov_estimate_rad / DEG, "between 2 and 60"));
                }
                if !(fov_max_error_rad.is_finite() && fov_max_error_rad >= 0.0 && fov_max_error_rad < fov_estimate_rad)
                {
                    return Err(Error::invalid(
                        "fov_max_error_deg",
                        fov_max_error_rad / DEG,
                        ">= 0 and below the FOV estimate",
                    ));
                }
                let w = f64::from(width_px);
                // 1 % margin on top of the stated error.
                let err = fov_max_error_rad + 0.01 * fov_estimate_rad;
                let f_est = focal_length_px_from_fov(fov_estimate_rad, w)?;
                let f_lo = focal_length_px_from_fov((fov_estimate_rad + err).min(170.0 * DEG), w)?;
                let f_hi = focal_length_px_from_fov((fov_estimate_rad - err).max(0.5 * DEG), w)?;
                Frame {
                    width: w,
                    height: f64::from(height_px),
                    center: [w / 2.0, f64::from(height_px) / 2.0],
                    f_lo,
                    f_hi,
                    f_est,
                    known: false,
                }
            }
        };
        let n = xy_px.len().min(params.max_centroids);
        let xy = &xy_px[..n];
        self.k1 = 0.0;
        self.outside.clear();
        // Cells at least one match radius wide (neighbour queries look one cell around), at most 48 per side so
        // that clearing the grid stays cheap.
        let r_grid =
            (params.match_radius_frac * frame.width.max(frame.height)).max(frame.width.max(frame.height) / 48.0);
        self.grid_centroids(xy, &frame, r_grid);
        // Rays.
        match optics {
            Optics::Camera(cam) => {
                cam.pixels_to_rays(xy, &mut self.rays);
            }
            Optics::Fov { .. } => {
                self.rays.clear();
                self.rays.extend(xy.iter().map(|&p| pinhole_ray(p, frame.center, frame.f_est)));
            }
        }
        let usable = self.rays.iter().filter(|v| v.iter().all(|c| c.is_finite())).count();
        if usable < 4 {
            return Ok(SolveOutcome::TooFewStars { got: usable });
        }
        // How far the edge ratios can move over the focal range. A ray at field angle `t` moves by about
        // `t^3 dF/F` relative to the pinhole scaling, so the ratios move by at most about `t_max^2 dF/F`; below
        // 10 % relative range this bound widens the tolerance, above it the ratios are computed at both ends.
        let half_diag = frame.center[0]
            .max(frame.width - frame.center[0])
            .hypot(frame.center[1].max(frame.height - frame.center[1]));
        let rel_range = frame.f_hi / frame.f_lo - 1.0;
        // The small-angle bound holds while it stays small; a frame much longer than its focal length (a strip
        // sensor, or a height that does not belong to the FOV) would make it wider than the whole ratio range,
        // so there the ratios are computed at both ends too.
        let bound = rel_range * (half_diag / frame.f_lo).powi(2);
        let wide = !frame.known && (rel_range > 0.1 || !(bound <= MAX_FOCAL_TOLERANCE));
        let tol_focal = if frame.known || wide { 0.0 } else { bound };
        if wide {
            self.rays_lo.clear();
            self.rays_lo.extend(xy.iter().map(|&p| pinhole_ray(p, frame.center, frame.f_lo)));
            self.rays_hi.clear();
            self.rays_hi.extend(xy.iter().map(|&p| pinhole_ray(p, frame.center, frame.f_hi)));
        }

        let largest_disc = index.scales_rad().iter().fold(0.0f64, |a, &s| a.max(s)) * index.params().pattern_fraction;
        let smallest_sep = index.params().min_separation_fraction
            * index.params().pattern_fraction
            * index.scales_rad().iter().fold(f64::INFINITY, |a, &s| a.min(s));
        let r_match_px = params.match_radius_frac * frame.width.max(frame.height);
        let bins = index.params().ratio_bins;
        let tol = params.pattern_tolerance + tol_focal;
        let m = n.min(params.pattern_checking_stars);
        let mut tried = 0usize;
        let mut patterns = 0usize;

        for l in 3..m {
            for k in 2..l {
                for j in 1..k {
                    for i in 0..j {
                        if should_stop(tried) || tried >= params.max_candidates {
                            return Ok(SolveOutcome::Timeout { tried });
                        }
                        let ids = [i, j, k, l];
                        let v = [self.rays[i], self.rays[j], self.rays[k], self.rays[l]];
                        let Some(g) = pattern_geometry(&v) else {
                            continue;
                        };
                        // The smallest angle the largest edge can have (at the longest focal length).
                        let (mut lo, mut hi) = ([0.0; 5], [0.0; 5]);
                        for q in 0..5 {
                            lo[q] = g.ratios[q] - tol;
                            hi[q] = g.ratios[q] + tol;
                        }
                        let mut min_largest = g.largest_edge_rad;
                        if wide {
                            for rays in [&self.rays_lo, &self.rays_hi] {
                                let w = [rays[i], rays[j], rays[k], rays[l]];
                                if let Some(gw) = pattern_geometry(&w) {
                                    for q in 0..5 {
                                        lo[q] = lo[q].min(gw.ratios[q] - tol);
                                        hi[q] = hi[q].max(gw.ratios[q] + tol);
                                    }
                                    min_largest = min_largest.min(gw.largest_edge_rad);
                                }
                            }
                        }
                        if min_largest > largest_disc * 1.02 || g.smallest_edge_rad < 0.5 * smallest_sep {
                            continue;
                        }
                        patterns += 1;
                        let mut b_lo = [0u32; 5];
                        let mut b_hi = [0u32; 5];
                        let mut q_lo = [0u16; 5];
                        let mut q_hi = [0u16; 5];
                        for q in 0..5 {
                            b_lo[q] = bin_of(lo[q], bins);
                            b_hi[q] = bin_of(hi[q], bins);
                            q_lo[q] = (lo[q].clamp(0.0, 1.0) * 65535.0).floor() as u16;
                            q_hi[q] = (hi[q].clamp(0.0, 1.0) * 65535.0).ceil() as u16;
                        }
                        let n_ranges = self.bucket_ranges(index, &b_lo, &b_hi);
                        let records = index.records();
                        // Touch the first record of every range, back to back, so that their cache misses overlap
                        // (the filter below would otherwise meet them one at a time between its branches).
                        let mut touch = 0u16;
                        for &(s0, s1) in &self.ranges[..n_ranges] {
                            if s0 < s1 {
                                touch ^= records[s0 as usize].ratios[0];
                            }
                        }
                        std::hint::black_box(touch); // the loads are the point: keep them
                        for r in 0..n_ranges {
                            let (s0, s1) = self.ranges[r];
                            for rec in &records[s0 as usize..s1 as usize] {
                                if !(0..5).all(|q| rec.ratios[q] >= q_lo[q] && rec.ratios[q] <= q_hi[q]) {
                                    continue;
                                }
                                tried += 1;
                                if let Some(ver) = self.test_candidate(
                                    catalog, index, rec, &g.order, &ids, xy, &frame, optics, params, r_match_px,
                                )? {
                                    // Accept only if the chance that any of the `tried` candidates so far is a
                                    // false match of this quality stays below the threshold (Bonferroni).
                                    if ver.p_false * tried as f64 >= params.false_match_threshold {
                                        continue;
                                    }
                                    let sol = self.refine(
                                        catalog, xy, sigma_px, &frame, optics, params, r_match_px, ver, tried, patterns,
                                    )?;
                                    if let Some(sol) = sol {
                                        return Ok(SolveOutcome::Solved(Box::new(sol)));
                                    }
                                }
                                if tried >= params.max_candidates {
                                    return Ok(SolveOutcome::Timeout { tried });
                                }
                            }
                        }
                    }
                }
            }
        }
        Ok(SolveOutcome::NoMatch { tried })
    }

    /// A camera for focal length `f` (the given camera in camera mode).
    fn camera_for(frame: &Frame, optics: Optics<'_>, f: f64, k1: f64) -> Result<Option<Camera>> {
        match optics {
            Optics::Camera(_) => Ok(None),
            Optics::Fov { width_px, height_px, .. } => {
                let mut p = CameraParams::pinhole(width_px, height_px, f);
                p.principal_point_px = frame.center;
                p.distortion.k1 = k1;
                Ok(Some(Camera::new(p)?))
            }
        }
    }

    /// Steps 4-5 of the module docs for one catalog record.
    #[allow(clippy::too_many_arguments)]
    fn test_candidate(
        &mut self,
        catalog: &Catalog,
        index: &PatternIndex,
        rec: &super::pattern_index::PatternRecord,
        order: &[usize; 4],
        ids: &[usize; 4],
        xy: &[[f64; 2]],
        frame: &Frame,
        optics: Optics<'_>,
        params: &SolveParams,
        r_match_px: f64,
    ) -> Result<Option<Verified>> {
        // A failed refinement of an earlier candidate may have left a fitted distortion behind.
        self.k1 = 0.0;
        let sv = index.pattern_star_v();
        let cat = [
            sv[usize::from(rec.stars[0])],
            sv[usize::from(rec.stars[1])],
            sv[usize::from(rec.stars[2])],
            sv[usize::from(rec.stars[3])],
        ];
        let px = [xy[ids[order[0]]], xy[ids[order[1]]], xy[ids[order[2]]], xy[ids[order[3]]]];
        let cat_sum = edge_sum(&cat);
        let mut f = frame.f_est;
        let mut img = [Vector3::zeros(); 4];
        if frame.known {
            for k in 0..4 {
                img[k] = self.rays[ids[order[k]]];
            }
            let s = edge_sum(&img);
            if ((s / cat_sum) - 1.0).abs() > params.pattern_tolerance {
                return Ok(None);
            }
        } else {
            for _ in 0..2 {
                for k in 0..4 {
                    img[k] = pinhole_ray(px[k], frame.center, f);
                }
                f *= edge_sum(&img) / cat_sum;
            }
            if !(f >= frame.f_lo && f <= frame.f_hi) {
                return Ok(None);
            }
            for k in 0..4 {
                img[k] = pinhole_ray(px[k], frame.center, f);
            }
        }
        let Ok(est) = quest_estimate(&img, &cat, &[1.0; 4]) else {
            return Ok(None);
        };
        let q = est.cam_from_icrs;
        let r_match_rad = r_match_px / f;
        for k in 0..4 {
            if angle_between(&img[k], &(q * cat[k])) > r_match_rad {
                return Ok(None);
            }
        }
        // Verification against the catalog stars imaged at (q, f).
        self.project_cone(catalog, frame, optics, &q, f, params.mag_limit_v, true)?;
        self.project(catalog, frame, optics, &q, f);
        let ps = index.pattern_stars();
        let pattern_cat = [
            ps[usize::from(rec.stars[0])] as usize,
            ps[usize::from(rec.stars[1])] as usize,
            ps[usize::from(rec.stars[2])] as usize,
            ps[usize::from(rec.stars[3])] as usize,
        ];
        let pattern_det = [ids[order[0]], ids[order[1]], ids[order[2]], ids[order[3]]];
        let p_false = self.evidence(catalog, xy, frame, params, r_match_px, &pattern_cat, &pattern_det);
        if p_false < params.false_match_threshold {
            Ok(Some(Verified { q, f, p_false, pattern_cat, pattern_det }))
        } else {
            Ok(None)
        }
    }

    /// Step 5 of the module docs: the false-match probability of the attitude that imaged `self.field` (which this
    /// sorts, brightest first). Catalog stars are taken brightest first, none with [`EVIDENCE_PLACE_CAP`] places
    /// already counted within [`EVIDENCE_SPREAD_FRAC`] of the frame's side; each is confirmed by the nearest unused
    /// centroid within `r_match_px` whose brightness rank is compatible ([`SolveParams::brightness_rank_factor`]).
    /// Under the hypothesis that the attitude is wrong, the centroids fall independently of the catalog, so star `j`
    /// is confirmed by chance with probability `q_j = n_j pi r^2 / (W H)` for the `n_j` centroids of compatible
    /// rank; after the `J` brightest evidence stars, `m_J` confirmed against the mean `sum q_j` is a Poisson tail ([`ln_poisson_tail`]). The
    /// depth `J` that gives the strongest evidence is the frame's own depth; the probability reported is the
    /// smallest tail times the number of depths compared (Bonferroni), so extra faint centroids or catalog stars
    /// below the frame's depth neither help nor hurt. The pattern's own four stars and centroids are never
    /// evidence.
    #[allow(clippy::too_many_arguments)]
    fn evidence(
        &mut self,
        catalog: &Catalog,
        xy: &[[f64; 2]],
        frame: &Frame,
        params: &SolveParams,
        r_match_px: f64,
        pattern_cat: &[usize; 4],
        pattern_det: &[usize; 4],
    ) -> f64 {
        let mags = catalog.mag_v();
        let by_mag = |a: &FieldStar, b: &FieldStar| {
            mags[a.catalog_index].total_cmp(&mags[b.catalog_index]).then(a.catalog_index.cmp(&b.catalog_index))
        };
        // Brightest first, sorted lazily: a wrong candidate is usually decided within the first few stars, so only
        // the brightest EVIDENCE_HEAD are ordered up front and the rest only if the scan gets there.
        let head = EVIDENCE_HEAD.min(self.field.len());
        if head < self.field.len() {
            self.field.select_nth_unstable_by(head, by_mag);
        }
        self.field[..head].sort_unstable_by(by_mag);
        let n = xy.len();
        self.used.clear();
        self.used.resize(n, false);
        for &d in pattern_det {
            self.used[d] = true;
        }
        // Places already holding evidence (the pattern's four centroids first): a catalog star with
        // EVIDENCE_PLACE_CAP of them within `spread` px is not an independent place on the sky.
        let spread2 = (EVIDENCE_SPREAD_FRAC * frame.width.max(frame.height)).powi(2);
        self.slotted.clear();
        self.slotted.extend(pattern_det.iter().map(|&d| xy[d]));
        let r2 = r_match_px * r_match_px;
        let q_per_centroid = std::f64::consts::PI * r2 / (frame.width * frame.height);
        let a = params.brightness_rank_factor;
        let (mut lambda, mut confirmed) = (0.0f64, 0usize);
        let mut best_ln = 0.0f64;
        let mut examined = 0usize;
        let ln_conclusive = params.false_match_threshold.ln() + CONCLUSIVE_MARGIN.ln();
        for j in 0..self.field.len() {
            if j == head {
                self.field[head..].sort_unstable_by(by_mag);
            }
            let s = self.field[j];
            if pattern_cat.contains(&s.catalog_index) {
                continue;
            }
            let lo_rank = ((((j + 1) as f64) / a).floor() as usize).saturating_sub(RANK_SLACK);
            if lo_rank >= n {
                break; // no centroid is bright enough to be this star or any fainter one
            }
            let p = s.pixel;
            let crowd = self.slotted.iter().filter(|o| (o[0] - p[0]).powi(2) + (o[1] - p[1]).powi(2) < spread2).count();
            if crowd >= EVIDENCE_PLACE_CAP {
                continue;
            }
            self.slotted.push(p);
            let lo = lo_rank;
            let hi = ((a * (j + 1) as f64).ceil() as usize + RANK_SLACK).min(n);
            let n_compatible = (hi - lo) - pattern_det.iter().filter(|&&d| d >= lo && d < hi).count();
            lambda += (n_compatible as f64 * q_per_centroid).min(1.0);
            examined += 1;
            let mut best = None;
            let mut best_d = r2;
            let used = &self.used;
            for_near_in(&self.grid, &self.cell_head, &self.cell_next, &self.outside, p, |c| {
                if c < lo || c >= hi || used[c] {
                    return;
                }
                let d = (xy[c][0] - p[0]).powi(2) + (xy[c][1] - p[1]).powi(2);
                if d < best_d || (d == best_d && best.is_some_and(|b| c < b)) {
                    best_d = d;
                    best = Some(c);
                }
            });
            if let Some(c) = best {
                self.used[c] = true;
                confirmed += 1;
                best_ln = best_ln.min(ln_poisson_tail(lambda, confirmed));
                if best_ln + (confirmed as f64).ln() < ln_conclusive {
                    // Conclusive: far below any threshold times any number of candidates; the rest of the scan could
                    // only make the probability smaller still (astrometry.net stops at a high log-odds too).
                    break;
                }
            } else if confirmed == 0 && examined >= 8 {
                // Eight evidence stars and not one confirmed: no depth can give this attitude support.
                break;
            }
        }
        (best_ln.exp() * confirmed.max(1) as f64).min(1.0)
    }

    /// Fills `self.cone` with the catalog stars within the field cone at `(q, f)` (widened by 3 % when `wide`, so
    /// it stays valid while refinement moves the attitude and focal length slightly).
    #[allow(clippy::too_many_arguments)]
    fn project_cone(
        &mut self,
        catalog: &Catalog,
        frame: &Frame,
        optics: Optics<'_>,
        q: &UnitQuaternion<f64>,
        f: f64,
        mag_limit_v: f64,
        wide: bool,
    ) -> Result<()> {
        let half_angle = match optics {
            Optics::Camera(c) => c.max_field_angle_rad(),
            Optics::Fov { .. } => {
                let dx = frame.center[0].max(frame.width - frame.center[0]);
                let dy = frame.center[1].max(frame.height - frame.center[1]);
                (dx.hypot(dy) / f).atan()
            }
        };
        let radius = half_angle * if wide { 1.03 } else { 1.0 } + crate::field::FIELD_CONE_MARGIN_RAD;
        self.cone_all.clear();
        catalog.stars_in_cone(&q.inverse_transform_vector(&Vector3::z()), radius, &mut self.cone_all)?;
        let mags = catalog.mag_v();
        self.cone_all.retain(|&i| f64::from(mags[i]) <= mag_limit_v);
        Ok(())
    }

    /// Projects the stars of `self.cone_all` at `(q, f)` into `self.field` (unsorted), keeping those on the sensor.
    /// (The same projection as [`crate::field`], without its brightness sort, which the hot path does not need.)
    fn project(&mut self, catalog: &Catalog, frame: &Frame, optics: Optics<'_>, q: &UnitQuaternion<f64>, f: f64) {
        let rot = q.to_rotation_matrix();
        self.field.clear();
        let v_all = catalog.v_icrs();
        for &i in &self.cone_all {
            let v_cam = rot * v_all[i];
            let pixel = match optics {
                Optics::Camera(c) => match c.ray_to_pixel(&v_cam) {
                    Ok(p) => p,
                    Err(_) => continue,
                },
                Optics::Fov { .. } => {
                    if !(v_cam.z > 0.0) {
                        continue;
                    }
                    let (ux, uy) = (v_cam.x / v_cam.z, v_cam.y / v_cam.z);
                    let s = 1.0 + self.k1 * (ux * ux + uy * uy);
                    [frame.center[0] + f * s * ux, frame.center[1] + f * s * uy]
                }
            };
            if pixel[0] >= 0.0 && pixel[1] >= 0.0 && pixel[0] < frame.width && pixel[1] < frame.height {
                self.field.push(FieldStar {
                    catalog_index: i,
                    hip: catalog.hip()[i],
                    pixel,
                    v_cam,
                    mag_v: catalog.mag_v()[i],
                });
            }
        }
    }

    /// Puts the centroids into a grid of square cells of side `cell_px` (once per solve), for neighbour queries
    /// within `cell_px`.
    fn grid_centroids(&mut self, xy: &[[f64; 2]], frame: &Frame, cell_px: f64) {
        let nx = ((frame.width / cell_px).ceil() as usize).clamp(1, 4096);
        let ny = ((frame.height / cell_px).ceil() as usize).clamp(1, 4096);
        self.grid = Grid { nx, ny, cell_px: (frame.width / nx as f64).max(frame.height / ny as f64) };
        self.cell_head.clear();
        self.cell_head.resize(nx * ny, u32::MAX);
        self.cell_next.clear();
        self.cell_next.resize(xy.len(), u32::MAX);
        for (c, p) in xy.iter().enumerate() {
            if let Some(k) = self.grid.cell(p[0], p[1]) {
                self.cell_next[c] = self.cell_head[k];
                self.cell_head[k] = c as u32;
            } else {
                self.outside.push(c as u32);
            }
        }
    }

    /// Step 6: match everything, re-estimate `F`, QUEST with per-star sigma.
    #[allow(clippy::too_many_arguments)]
    fn refine(
        &mut self,
        catalog: &Catalog,
        xy: &[[f64; 2]],
        sigma_px: Option<&[f64]>,
        frame: &Frame,
        optics: Optics<'_>,
        params: &SolveParams,
        r_match_px: f64,
        ver: Verified,
        tried: usize,
        patterns: usize,
    ) -> Result<Option<Solution>> {
        let mut q = ver.q;
        let mut f = ver.f;
        let mut radius = r_match_px;
        let mut cov = Matrix3::zeros();
        // `self.cone_all` still holds the (widened) cone of the verification at this attitude.
        self.prev_match.clear();
        self.k1 = 0.0;
        let mut f_prev = f64::NAN;
        let mut k1_prev = f64::NAN;
        // Two passes in FOV mode: a pinhole, then (with at least `MIN_MATCHES_FOR_K1` matches) with the radial
        // distortion `k1` fitted too. The distortion is kept only when it at least halves the RMS pixel residual:
        // over a 10 deg field `k1` is weakly determined, and a fit to centroid noise moves the focal length and
        // the boresight more than it helps; a lens whose distortion shows (a 20 deg phone lens: 1.9 px -> 0.2 px)
        // clears that bar by far.
        let mut pinhole_state = None;
        for pass in 0..2 {
            if pass == 1 {
                let count = self.match_of.iter().filter(|&&s| s != usize::MAX).count();
                if frame.known || count < MIN_MATCHES_FOR_K1 {
                    break;
                }
                // Cheap test first: the chi-square drop one Gauss-Newton step with `k1` predicts at the pinhole
                // solution (`b^T A^-1 b`); the pass runs only when it predicts at least half of the chi-square gone
                // (outlier matches at the first radius dilute it; the final test below is on the fitted RMS).
                let (jtj, jtr, chi2) = self.normal_equations(xy, frame.center, f, 0.0, true, |_| 1.0);
                let gain = jtj.cholesky().map_or(0.0, |ch| jtr.dot(&ch.solve(&jtr)));
                if !(gain >= 0.5 * chi2) {
                    break;
                }
                pinhole_state = Some((q, f, cov, radius, rms_of(&self.resid)));
                self.prev_match.clear();
            }
            for iter in 0..MAX_REFINE_ITERATIONS {
                self.project(catalog, frame, optics, &q, f);
                self.match_all(xy, radius);
                if iter == 0 && pass == 0 {
                    // Later radii are smaller and the attitude moves by far less than a pixel: only the stars with a
                    // centroid within the match radius can match again, so the cone shrinks to those.
                    self.cone_all.clear();
                    for (si, s) in self.field.iter().enumerate() {
                        if self.nearest_c[si].1 != usize::MAX {
                            self.cone_all.push(s.catalog_index);
                        }
                    }
                }
                self.gate(xy, sigma_px, params, GateFit { f, center: frame.center, fit_f: !frame.known });
                self.match_cat.clear();
                for &s in &self.match_of {
                    self.match_cat.push(if s == usize::MAX { usize::MAX } else { self.field[s].catalog_index });
                }
                // Converged: the same matches, and a focal length that no longer moves (the focal length and the
                // attitude are fitted in turn, each from the other's last value).
                if iter > 0
                    && self.match_cat == self.prev_match
                    && (f - f_prev).abs() <= 1e-9 * f
                    && (self.k1 - k1_prev).abs() <= 1e-9
                {
                    break;
                }
                f_prev = f;
                k1_prev = self.k1;
                self.prev_match.clone_from(&self.match_cat);
                let count = self.match_of.iter().filter(|&&s| s != usize::MAX).count();
                if count < 4 {
                    return Ok(None);
                }
                // Focal length and radial distortion (FOV mode): one Gauss-Newton step on the pixel residuals of the
                // model `x = c + F s u`, `u = (vx / vz, vy / vz)`, `s = 1 + k1 |u|^2`, `v = R r`, in a small
                // camera-frame rotation `w` (`v -> v + w x v`), the focal length and `k1` together (fitting them in
                // turn converges slowly; jointly in two or three steps). `k1` takes part only with enough matches to
                // constrain it; otherwise its row is pinned (step 0) and the model stays a pinhole.
                if !frame.known {
                    let fit_k1 = pass == 1;
                    let k1 = self.k1;
                    let (mut jtj, mut jtr, _) = self.normal_equations(xy, frame.center, f, k1, fit_k1, |_| 1.0);
                    if !fit_k1 {
                        jtj[(4, 4)] = 1.0;
                        jtr[4] = 0.0;
                    }
                    if let Some(step) = jtj.cholesky().map(|ch| ch.solve(&jtr)) {
                        let f_new = f + step[3];
                        if f_new.is_finite() && f_new > 0.0 {
                            f = f_new;
                        }
                        let k1_new = if fit_k1 { k1 + step[4] } else { 0.0 };
                        if k1_new.is_finite() {
                            self.k1 = k1_new.clamp(-MAX_FITTED_K1, MAX_FITTED_K1);
                        }
                    }
                }
                self.obs.clear();
                self.refv.clear();
                self.sig.clear();
                for (c, &s) in self.match_of.iter().enumerate() {
                    if s == usize::MAX {
                        continue;
                    }
                    let ray = match optics {
                        Optics::Camera(_) => self.rays[c],
                        Optics::Fov { .. } => radial_ray(xy[c], frame.center, f, self.k1),
                    };
                    if !ray.iter().all(|v| v.is_finite()) {
                        continue;
                    }
                    self.obs.push(ray);
                    self.refv.push(catalog.v_icrs()[self.field[s].catalog_index]);
                    let sp = sigma_px.map_or(params.default_sigma_px, |s| s[c]);
                    self.sig.push(sp / f);
                }
                let Ok(est) = quest_estimate(&self.obs, &self.refv, &self.sig) else {
                    return Ok(None);
                };
                q = est.cam_from_icrs;
                cov = est.covariance_cam_rad2
                    * posterior_factor(2.0 * est.loss, (2 * est.n_stars).saturating_sub(3) as f64, sigma_px.is_some());
                // Robust scale of the residuals: for 2-D Gaussian errors the median residual is 1.177 sigma, so
                // outliers (false stars on faint catalog stars) do not widen the next match radius.
                self.resid.clear();
                for (o, r) in self.obs.iter().zip(&self.refv) {
                    // Chord of unit vectors: the angle to 1e-13 relative at these sizes, without an atan2.
                    self.resid.push((o - q * r).norm() * f);
                }
                let mid = self.resid.len() / 2;
                self.resid.select_nth_unstable_by(mid, f64::total_cmp);
                let sigma_px_robust = self.resid[mid] / 1.177;
                radius = r_match_px.min((5.0 * sigma_px_robust).max(1.5));
            }
        }
        if let Some((q0, f0, cov0, radius0, rms0)) = pinhole_state {
            if !(rms_of(&self.resid) < 0.5 * rms0) {
                (q, f, cov, radius) = (q0, f0, cov0, radius0);
                self.k1 = 0.0;
            }
        }
        // Final matches at the final attitude, gated as in the loop.
        self.project(catalog, frame, optics, &q, f);
        self.match_all(xy, radius);
        self.gate(xy, sigma_px, params, GateFit { f, center: frame.center, fit_f: !frame.known });
        let own;
        let cam = match optics {
            Optics::Camera(c) => c,
            Optics::Fov { .. } => {
                // A fitted distortion that folds over inside the frame (the camera model refuses it) is not a
                // lens: fall back to the pinhole.
                own = match Self::camera_for(frame, optics, f, self.k1) {
                    Ok(c) => c,
                    Err(_) => {
                        self.k1 = 0.0;
                        self.project(catalog, frame, optics, &q, f);
                        self.match_all(xy, radius);
                        self.gate(xy, sigma_px, params, GateFit { f, center: frame.center, fit_f: !frame.known });
                        Self::camera_for(frame, optics, f, 0.0)?
                    }
                };
                match own.as_ref() {
                    Some(c) => c,
                    None => return Ok(None),
                }
            }
        };
        let mut matches = Vec::new();
        let mut ss = 0.0;
        for (c, &s) in self.match_of.iter().enumerate() {
            if s == usize::MAX {
                continue;
            }
            let fs = self.field[s];
            let Ok(ray) = cam.pixel_to_ray(xy[c]) else {
                continue;
            };
            let residual_rad = angle_between(&ray, &(q * catalog.v_icrs()[fs.catalog_index]));
            ss += residual_rad * residual_rad;
            matches.push(MatchedStar {
                centroid_index: c,
                catalog_index: fs.catalog_index,
                hip: fs.hip,
                pixel: xy[c],
                predicted_pixel: fs.pixel,
                residual_rad,
            });
        }
        if matches.len() < 4 {
            return Ok(None);
        }
        let rms_residual_rad = (ss / matches.len() as f64).sqrt();
        // The angle between the rays of opposite edge midpoints (the camera's definition; for a pinhole
        // `2 atan(W / 2F)`), with the fitted distortion in FOV mode.
        let (fov_x_rad, fov_y_rad) = (cam.fov_x_rad(), cam.fov_y_rad());
        let optics_sigma = if frame.known { OpticsSigma::default() } else { self.optics_sigma(xy, frame, f) };
        if !frame.known {
            // The focal length (and k1) were fitted with the attitude: the attitude covariance is the rotation block
            // of the joint fit's inverse normal matrix (weighted by the centroid sigmas), so a field whose stars sit
            // off-centre reports the scale-attitude coupling it has. Scaled like QUEST's.
            if let Some(p) = self.joint_attitude_covariance(xy, frame, f, sigma_px, params) {
                cov = p;
            }
        }
        if let Some(sig) = sigma_px {
            let fitted = 3 + usize::from(!frame.known) + usize::from(!frame.known && self.k1 != 0.0);
            if !residuals_consistent(&matches, sig, f, fitted, params.max_residual_ratio) {
                return Ok(None);
            }
        }
        let refined = Refined { catalog, matches: &matches, q: &q, cov: &cov, sigma_px, params, f };
        if !self.halves_agree(cam, &refined) {
            return Ok(None);
        }
        cov = single_star_covariance(&refined);
        // Determined well enough to be called solved (a cluster, a few stars on one side: an honest covariance
        // can be too wide for any use; the search goes on).
        if !(cov[(0, 0)].max(cov[(1, 1)]).sqrt() <= params.max_sigma_cross_rad
            && cov[(2, 2)].sqrt() <= params.max_sigma_roll_rad)
        {
            return Ok(None);
        }
        // (After everything that reads `self.field` through `self.match_of`: `evidence` sorts it.)
        // The refined attitude must still be what the catalog supports (the refinement may have dropped matches or
        // moved): the same evidence test at the final attitude, with the same multiple-comparison correction.
        let p_final = self.evidence(catalog, xy, frame, params, r_match_px, &ver.pattern_cat, &ver.pattern_det);
        if p_final * tried as f64 >= params.false_match_threshold {
            return Ok(None);
        }
        let false_match_probability = p_final.max(ver.p_false);
        Ok(Some(Solution {
            cam_from_icrs: q,
            pointing: pointing_from_cam_from_icrs(&q),
            covariance_cam_rad2: cov,
            focal_length_px: f,
            focal_length_estimated: !frame.known,
            distortion_k1: if frame.known { 0.0 } else { self.k1 },
            fov_x_rad,
            fov_y_rad,
            optics_sigma,
            matches,
            rms_residual_rad,
            false_match_probability,
            candidates_tried: tried,
            patterns_tried: patterns,
        }))
    }

    /// Consistency of the refined solution: the attitude fitted to the better-fitting half of the matches (the
    /// smallest residuals, at least 4) must agree with the whole fit within their covariances (`d^T (P + P_h)^-1 d`
    /// below [`HALVES_CHI2_MAX`]). A refinement that settled on a compromise between right stars and a few false
    /// matches (all residuals a few pixels, its own scatter making the radius and the covariance wide) fails it:
    /// the right stars alone point elsewhere. Fewer than 8 matches: not tested.
    fn halves_agree(&mut self, cam: &Camera, r: &Refined<'_>) -> bool {
        let Refined { catalog, matches, q, cov, sigma_px, params, f } = *r;
        if matches.len() < 8 {
            return true;
        }
        // Every match's ray, catalog direction and sigma; then concentration steps of least trimmed squares
        // (Rousseeuw): the half with the smallest residuals at the current attitude, refitted, three times.
        self.obs.clear();
        self.refv.clear();
        self.sig.clear();
        for m in matches {
            let Ok(ray) = cam.pixel_to_ray(m.pixel) else { continue };
            self.obs.push(ray);
            self.refv.push(catalog.v_icrs()[m.catalog_index]);
            self.sig.push(sigma_px.map_or(params.default_sigma_px, |v| v[m.centroid_index]) / f);
        }
        let n = self.obs.len();
        let half = (n / 2).max(4);
        if n < 8 {
            return true;
        }
        let mut q_half = *q;
        let mut est = None;
        let (mut ho, mut hr, mut hs) = (Vec::with_capacity(half), Vec::with_capacity(half), Vec::with_capacity(half));
        for _ in 0..3 {
            self.z.clear();
            self.z.extend((0..n).map(|i| (self.obs[i] - q_half * self.refv[i]).norm() / self.sig[i]));
            self.resid.clone_from(&self.z);
            self.resid.select_nth_unstable_by(half - 1, f64::total_cmp);
            let cut = self.resid[half - 1];
            ho.clear();
            hr.clear();
            hs.clear();
            for i in (0..n).filter(|&i| self.z[i] <= cut).take(half) {
                ho.push(self.obs[i]);
                hr.push(self.refv[i]);
                hs.push(self.sig[i]);
            }
            let Ok(e) = quest_estimate(&ho, &hr, &hs) else { return true };
            q_half = e.cam_from_icrs;
            est = Some(e);
        }
        let Some(est) = est else { return true };
        let p_half = est.covariance_cam_rad2
            * posterior_factor(2.0 * est.loss, (2 * est.n_stars).saturating_sub(3) as f64, sigma_px.is_some());
        let d = (est.cam_from_icrs * q.inverse()).scaled_axis();
        let Some(inv) = (cov + p_half).try_inverse() else { return true };
        let chi2 = (d.transpose() * inv * d)[(0, 0)];
        !(chi2 > HALVES_CHI2_MAX)
    }

    /// The attitude covariance (camera frame, rad^2) of the final FOV-mode fit: the `w` block of the inverse of the
    /// weighted normal matrix in `(w, F, k1)` (`k1` only when kept), times `posterior_factor` of the weighted
    /// residuals. `None` when singular or without spare degrees of freedom.
    fn joint_attitude_covariance(
        &self,
        xy: &[[f64; 2]],
        frame: &Frame,
        f: f64,
        sigma_px: Option<&[f64]>,
        params: &SolveParams,
    ) -> Option<Matrix3<f64>> {
        let with_k1 = self.k1 != 0.0;
        let weight = |c: usize| sigma_px.map_or(params.default_sigma_px, |v| v[c]).powi(-2);
        let (mut jtj, _, chi2) = self.normal_equations(xy, frame.center, f, self.k1, with_k1, weight);
        if !with_k1 {
            jtj[(4, 4)] = 1.0; // pinned: no k1 column
        }
        let n_obs = 2 * self.match_of.iter().filter(|&&s| s != usize::MAX).count();
        let n_par = if with_k1 { 5 } else { 4 };
        let inv = (n_obs > n_par).then(|| jtj.try_inverse()).flatten()?;
        let factor = posterior_factor(chi2, (n_obs - n_par) as f64, sigma_px.is_some());
        let p: Matrix3<f64> = inv.fixed_view::<3, 3>(0, 0).into();
        (factor.is_finite() && factor > 0.0 && p.iter().all(|v| v.is_finite())).then(|| p * factor)
    }

    /// [`OpticsSigma`] of the final FOV-mode fit at `(f, self.k1)` over the final matches (`self.field` projected at
    /// the final attitude).
    fn optics_sigma(&self, xy: &[[f64; 2]], frame: &Frame, f: f64) -> OpticsSigma {
        let with_k1 = self.k1 != 0.0;
        let (mut jtj, _, chi2) = self.normal_equations(xy, frame.center, f, self.k1, with_k1, |_| 1.0);
        let n_obs = 2 * self.match_of.iter().filter(|&&s| s != usize::MAX).count();
        let n_par = if with_k1 { 5 } else { 4 };
        if !with_k1 {
            jtj[(4, 4)] = 1.0; // pinned: no k1 column
        }
        let Some(inv) = (n_obs > n_par).then(|| jtj.try_inverse()).flatten() else {
            return OpticsSigma::default();
        };
        let cov = inv * (chi2 / (n_obs - n_par) as f64);
        let var_f = cov[(3, 3)].max(0.0);
        let var_k = if with_k1 { cov[(4, 4)].max(0.0) } else { 0.0 };
        // d(FOV)/d(F, k1) by central differences of the FOV-mode model's own rays (`radial_ray`, the model the
        // final camera is built from; no camera construction, which costs 0.2 ms with distortion). Steps far
        // inside the sigmas and far above rounding.
        let (w, h) = (frame.width, frame.height);
        let fov_at = |ff: f64, kk: f64| -> (f64, f64) {
            let ray = |p: [f64; 2]| radial_ray(p, frame.center, ff, kk);
            (
                angle_between(&ray([0.0, h / 2.0]), &ray([w, h / 2.0])),
                angle_between(&ray([w / 2.0, 0.0]), &ray([w / 2.0, h])),
            )
        };
        let grad = |step: f64, along_f: bool| -> (f64, f64) {
            let (a, b) = if along_f {
                (fov_at(f + step, self.k1), fov_at(f - step, self.k1))
            } else {
                (fov_at(f, self.k1 + step), fov_at(f, self.k1 - step))
            };
            let g = ((a.0 - b.0) / (2.0 * step), (a.1 - b.1) / (2.0 * step));
            if g.0.is_finite() && g.1.is_finite() { g } else { (0.0, 0.0) }
        };
        let gf = grad(1e-4 * f, true);
        let gk = if with_k1 { grad(1e-4, false) } else { (0.0, 0.0) };
        let cfk = if with_k1 { cov[(3, 4)] } else { 0.0 };
        let var_fov = |a: f64, b: f64| (a * a * var_f + 2.0 * a * b * cfk + b * b * var_k).max(0.0);
        OpticsSigma {
            focal_length_px: var_f.sqrt(),
            distortion_k1: var_k.sqrt(),
            fov_x_rad: var_fov(gf.0, gk.0).sqrt(),
            fov_y_rad: var_fov(gf.1, gk.1).sqrt(),
        }
    }

    /// Gauss-Newton normal equations `(J^T W J, J^T W r, r^T W r)` of the FOV-mode model (pixel residuals of the
    /// matched centroids, `self.match_of` into `self.field`) in `(w, F, k1)` at `(f, k1)`, with the weight
    /// `weight(c)` of centroid `c` (1 / sigma^2, px^-2; 1 for the unweighted fit); the `k1` column is zero unless
    /// `with_k1`.
    fn normal_equations(
        &self,
        xy: &[[f64; 2]],
        center: [f64; 2],
        f: f64,
        k1: f64,
        with_k1: bool,
        weight: impl Fn(usize) -> f64,
    ) -> (nalgebra::Matrix5<f64>, nalgebra::Vector5<f64>, f64) {
        let mut jtj = nalgebra::Matrix5::<f64>::zeros();
        let mut jtr = nalgebra::Vector5::<f64>::zeros();
        let mut chi2 = 0.0;
        for (c, &s) in self.match_of.iter().enumerate() {
            if s == usize::MAX {
                continue;
            }
            let (rows, res) = model_rows(&self.field[s].v_cam, xy[c], center, f, k1, with_k1);
            let wc = weight(c);
            for (row, r) in rows.iter().zip(res) {
                jtj += row * row.transpose() * wc;
                jtr += row * (r * wc);
                chi2 += r * r * wc;
            }
        }
        (jtj, jtr, chi2)
    }

    /// Drops from `self.match_of` every match whose pixel residual at the current projection (`self.field`),
    /// corrected for its leverage (the deleted residual of `deleted_residual`: what it would be in a fit without
    /// the star), is improbable: above `outlier_gate_sigma` times its own sigma (the caller's, else the default) times the robust
    /// scale of all the normalised residuals (their median over 1.1774, the median of a 2-D Gaussian's radius in
    /// sigmas). With the caller's sigmas the scale is at least 1, so honest sigmas gate at `outlier_gate_sigma`;
    /// without them the default sigma is only a placeholder and the scale goes both ways, down to
    /// [`MIN_GATE_SIGMA_PX`] (a false match at the frame's edge 1.7 px from its star, pulling the fitted focal
    /// length, stayed inside a 2.5 px gate of stars measured to 0.3 px). Recomputed at every round of the
    /// refinement, so a star dropped while the attitude was still rough comes back once it fits. A hot pixel or a
    /// false source on a catalog star whose own image is missing fits badly at its small sigma and leaves the fit.
    fn gate(&mut self, xy: &[[f64; 2]], sigma_px: Option<&[f64]>, params: &SolveParams, fit: GateFit) {
        let sigma_of = |c: usize| sigma_px.map_or(params.default_sigma_px, |v| v[c]);
        // The hat matrix of the weighted fit in (w, F, k1) (the columns the solve fits; the others pinned).
        let with_k1 = fit.fit_f && self.k1 != 0.0;
        let mut jtj = nalgebra::Matrix5::<f64>::zeros();
        self.gate_rows.clear();
        for (c, &s) in self.match_of.iter().enumerate() {
            if s == usize::MAX {
                continue;
            }
            let (mut rows, _) = model_rows(&self.field[s].v_cam, xy[c], fit.center, fit.f, self.k1, with_k1);
            if !fit.fit_f {
                for r in &mut rows {
                    r[3] = 0.0;
                }
            }
            let sigma = sigma_of(c);
            let w = 1.0 / (sigma * sigma);
            for row in &rows {
                jtj += row * row.transpose() * w;
            }
            let p = self.field[s].pixel;
            self.gate_rows.push(GateRow { c, rows, e: [xy[c][0] - p[0], xy[c][1] - p[1]], sigma });
        }
        if !fit.fit_f {
            jtj[(3, 3)] = 1.0;
        }
        if !with_k1 {
            jtj[(4, 4)] = 1.0;
        }
        let n_par = 3 + usize::from(fit.fit_f) + usize::from(with_k1);
        let inv = (2 * self.gate_rows.len() > n_par + 1).then(|| jtj.try_inverse()).flatten();
        // Normalised deleted residual (`deleted_residual`): the residual the star would have in a fit without
        // it. A false match that alone pulls a parameter (one star on the far side of a cluster, dragging the
        // focal length) hides its misfit in the fit; left out, it shows.
        self.gate_z.clear();
        self.z.clear();
        for g in &self.gate_rows {
            let z = deleted_residual(g, inv.as_ref());
            self.gate_z.push(z);
            self.z.push(z);
        }
        if self.z.len() < 2 {
            return;
        }
        let mid = self.z.len() / 2;
        self.z.select_nth_unstable_by(mid, f64::total_cmp);
        let floor = if sigma_px.is_some() { 1.0 } else { MIN_GATE_SIGMA_PX / params.default_sigma_px };
        let limit = params.outlier_gate_sigma * (self.z[mid] / 1.1774).max(floor);
        for (g, &z) in self.gate_rows.iter().zip(&self.gate_z) {
            if !(z <= limit) {
                self.match_of[g.c] = usize::MAX;
            }
        }
    }

    /// One-to-one matching of centroids to `self.field` within `radius` px, by mutual nearest neighbours: centroid
    /// `c` and field star `s` match when `s` is the nearest star to `c` and `c` the nearest centroid to `s`. The
    /// result does not depend on the order of either list (ties aside). A centroid whose second-nearest star is
    /// less than twice as far as its nearest (a centroid between the two members of a double star) is left
    /// unmatched: either assignment is a fixed point of the refinement, so keeping it would make the result depend
    /// on the candidate it started from. Fills `self.match_of`.
    fn match_all(&mut self, xy: &[[f64; 2]], radius: f64) {
        let n = xy.len();
        let r2 = radius * radius;
        self.nearest_s.clear();
        self.nearest_s.resize(n, (f64::INFINITY, usize::MAX));
        self.second_s.clear();
        self.second_s.resize(n, f64::INFINITY);
        self.nearest_c.clear();
        for si in 0..self.field.len() {
            let p = self.field[si].pixel;
            let mut best = (f64::INFINITY, usize::MAX);
            let nearest_s = &mut self.nearest_s;
            let second_s = &mut self.second_s;
            let visit = |c: usize| {
                let d = (xy[c][0] - p[0]).powi(2) + (xy[c][1] - p[1]).powi(2);
                if d > r2 {
                    return;
                }
                if d < best.0 || (d == best.0 && c < best.1) {
                    best = (d, c);
                }
                let e = &mut nearest_s[c];
                if d < e.0 || (d == e.0 && si < e.1) {
                    second_s[c] = e.0;
                    *e = (d, si);
                } else if d < second_s[c] {
                    second_s[c] = d;
                }
            };
            for_near_in(&self.grid, &self.cell_head, &self.cell_next, &self.outside, p, visit);
            self.nearest_c.push(best);
        }
        self.match_of.clear();
        for c in 0..n {
            let s = self.nearest_s[c].1;
            let mutual = s != usize::MAX && self.nearest_c[s].1 == c;
            // Squared distances: "second less than twice as far" is `second < 4 nearest`.
            let ambiguous = self.second_s[c] < 4.0 * self.nearest_s[c].0;
            self.match_of.push(if mutual && !ambiguous { s } else { usize::MAX });
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The closed-form deleted residual equals `sqrt(sum_k (v_k . e)^2 / (1 - min(l_k, cap))) / sigma` from an
    /// iterative eigen-decomposition of the hat-matrix block, below and above the leverage cap.
    #[test]
    fn deleted_residual_matches_the_eigen_decomposition() {
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
        };
        for trial in 0..200 {
            let m = nalgebra::Matrix5::from_fn(|_, _| next());
            let scale = if trial % 2 == 0 { 0.3 } else { 3.0 }; // small and large leverages
            let inv = m * m.transpose() * scale + nalgebra::Matrix5::identity() * 1e-3;
            let rows = [nalgebra::Vector5::from_fn(|_, _| next()), nalgebra::Vector5::from_fn(|_, _| next())];
            let g = GateRow { c: 0, rows, e: [next(), next()], sigma: 0.7 + next() };
            let w = 1.0 / (g.sigma * g.sigma);
            let h = nalgebra::Matrix2::new(
                rows[0].dot(&(inv * rows[0])),
                rows[0].dot(&(inv * rows[1])),
                rows[1].dot(&(inv * rows[0])),
                rows[1].dot(&(inv * rows[1])),
            ) * w;
            let eig = h.symmetric_eigen();
            let e = nalgebra::Vector2::new(g.e[0], g.e[1]);
            let q: f64 = (0..2)
                .map(|k| {
                    eig.eigenvectors.column(k).dot(&e).powi(2) / (1.0 - eig.eigenvalues[k].clamp(0.0, MAX_GATE_LEVERAGE))
                })
                .sum();
            let want = q.sqrt() / g.sigma;
            let got = deleted_residual(&g, Some(&inv));
            assert!((got - want).abs() <= 1e-9 * want.max(1.0), "trial {trial}: {got} vs {want}");
        }
        let g = GateRow { c: 0, rows: [nalgebra::Vector5::zeros(); 2], e: [3.0, 4.0], sigma: 2.0 };
        assert_eq!(deleted_residual(&g, None), 2.5);
    }
}
