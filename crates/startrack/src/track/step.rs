//! One tracking frame: steps 1-6 of the tracker's module docs (prediction, windows, windowed centroiding, the
//! gates, QUEST with outlier rejection, the loss rules and the chance test), and the per-star running flux of
//! step 7. The state machine (`mod.rs`) calls [`TrackStage::track`] when it holds a valid attitude, and decides
//! with the result (tracking, coasting, reacquiring); the rate update is its job too.
//!
//! May touch: only the stage's own buffers (the field, the tracked stars and their windows, the per-star scratch,
//! the flux records) and its windowed detector. Reads the configuration, catalog, camera and rate filter
//! ([`TrackEnv`]) and the last valid attitude; never changes the tracker's state (valid attitude, rate, coast
//! count, acquirer).

#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x <= y)` on purpose: it also rejects NaN

use nalgebra::{UnitQuaternion, Vector3};

use super::{RateFilter, TrackFailure, TrackedStar, TrackerConfig, Valid};
use crate::attitude::{AttitudeEstimate, quest_estimate};
use crate::camera::Camera;
use crate::catalog::Catalog;
use crate::detect::image::AnyFrame;
use crate::detect::{Detector, Window, WindowResult, WindowStatus};
use crate::error::Result;
use crate::field::{FieldScratch, FieldStar, stars_in_field_into};
use crate::units::angle_between;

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

#[derive(Debug, Clone, Copy)]
pub(super) struct FluxRecord {
    pub(super) catalog_index: usize,
    pub(super) flux_dn: f64,
}

pub(super) struct Solved {
    pub(super) estimate: AttitudeEstimate,
    pub(super) rms_rad: f64,
    pub(super) chi2: f64,
}

/// What a tracking frame reads of the tracker.
#[derive(Clone, Copy)]
pub(super) struct TrackEnv<'a> {
    pub(super) cfg: &'a TrackerConfig,
    pub(super) catalog: &'a Catalog,
    pub(super) camera: &'a Camera,
    pub(super) rate: &'a RateFilter,
}

/// The tracking stage: its windowed detector and every buffer of a tracking frame (reused every frame).
pub(super) struct TrackStage {
    pub(super) detector: Detector,
    pub(super) field_scratch: FieldScratch,
    pub(super) field: Vec<FieldStar>,
    pub(super) stars: Vec<TrackedStar>,
    pub(super) windows: Vec<Window>,
    pub(super) results: Vec<WindowResult>,
    pub(super) psf: Vec<f64>,
    pub(super) meas_sigma: Vec<f64>,
    pub(super) psf_sigma: Vec<f64>,
    pub(super) used: Vec<usize>,
    pub(super) v_cam: Vec<Vector3<f64>>,
    pub(super) v_icrs: Vec<Vector3<f64>>,
    pub(super) sigma_rad: Vec<f64>,
    /// Running flux per tracked catalog star (sorted by catalog index), and the next frame's.
    pub(super) flux: Vec<FluxRecord>,
    pub(super) flux_next: Vec<FluxRecord>,
    /// Flux times `10^(0.4 V)` of the matched stars, sorted (the magnitude law of new stars).
    pub(super) law: Vec<f64>,
}

impl TrackStage {
    /// A stage for `cfg` (validated by the caller). Errors: the detector's.
    pub(super) fn new(cfg: &TrackerConfig) -> Result<Self> {
        let n = cfg.max_stars;
        Ok(TrackStage {
            detector: Detector::new(cfg.detect)?,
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

    /// Steps 1-6 of the tracker's module docs on `frame` at `time_s`, from the last valid attitude `valid`: the
    /// predicted attitude and the solved frame, or why the frame fails.
    pub(super) fn track(
        &mut self,
        env: &TrackEnv<'_>,
        frame: &AnyFrame<'_>,
        time_s: f64,
        valid: &Valid,
    ) -> std::result::Result<(UnitQuaternion<f64>, Solved), TrackFailure> {
        let dt = time_s - valid.time_s;
        let q_pred = env.rate.predict(&valid.cam_from_icrs, dt);
        // 1-2: predictions and windows.
        self.predict_windows(env, &q_pred, valid, dt)?;
        // 3: windowed centroiding.
        self.detector.measure_windows_any(frame, &self.windows, &mut self.results);
        // 4: gates.
        let chance_windows = self.gate_measurements(env);
        self.gate_shapes(env.cfg);
        self.drop_double_matches();
        // 5-6: QUEST with outlier rejection, the loss rules and the chance test.
        let solved = self.fit(env, chance_windows)?;
        Ok((q_pred, solved))
    }

    /// Steps 1-2: the catalog stars in the field at `q_pred` (brightest first, down to `mag_limit_v +
    /// neighbour_delta_mag` for the ambiguity test) and a window per unambiguous star down to `mag_limit_v`, at most
    /// `max_stars`, sized by the prediction sigma (`dt` since the last valid attitude).
    fn predict_windows(
        &mut self,
        env: &TrackEnv<'_>,
        q_pred: &UnitQuaternion<f64>,
        valid: &Valid,
        dt: f64,
    ) -> std::result::Result<(), TrackFailure> {
        let cfg = *env.cfg;
        let f_px = env.camera.params().focal_length_px;
        let c_px = env.camera.params().principal_point_px;
        let var_rate = env.rate.variance_rad2_s2();
        let p = &valid.covariance;
        let s_cross2 = 0.5 * (p[(0, 0)] + p[(1, 1)]) + 0.5 * (var_rate.x + var_rate.y) * dt * dt;
        let s_roll2 = p[(2, 2)] + var_rate.z * dt * dt;
        self.stars.clear();
        self.windows.clear();
        let neighbour_limit = cfg.mag_limit_v + cfg.neighbour_delta_mag;
        if stars_in_field_into(
            env.catalog,
            env.camera,
            q_pred,
            Some(neighbour_limit),
            &mut self.field_scratch,
            &mut self.field,
        )
        .is_err()
        {
            return Err(TrackFailure::TooFewMatches { matched: 0 });
        }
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
        Ok(())
    }

    /// Step 4's position and flux gates on the measured windows; marks the stars that pass as matched and returns
    /// how many windows measured a star (the chance test's trials).
    fn gate_measurements(&mut self, env: &TrackEnv<'_>) -> usize {
        let cfg = *env.cfg;
        let law = self.flux_law();
        let first_frame = self.flux.is_empty();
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
                        (l * 10f64.powf(-0.4 * f64::from(env.catalog.mag_v()[s.catalog_index])), cfg.flux_ratio_new)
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
        chance_windows
    }

    /// Step 4's shape gate: with at least 3 measured PSF widths, a matched star whose width is beyond a factor
    /// `psf_ratio_max` of the frame median either way is dropped.
    fn gate_shapes(&mut self, cfg: &TrackerConfig) {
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
    }

    /// Step 4's last gate: two matched windows measuring the same spot (within 2 px) are both dropped.
    fn drop_double_matches(&mut self) {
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
    }

    /// Steps 5-6: QUEST on the matched stars with per-star sigmas, the worst star beyond `outlier_k_sigma` removed
    /// and QUEST rerun while enough remain; then the loss rules (too few matches, a residual jump, a degenerate
    /// geometry) and the chance test over the `chance_windows` measured windows.
    fn fit(&mut self, env: &TrackEnv<'_>, chance_windows: usize) -> std::result::Result<Solved, TrackFailure> {
        let cfg = *env.cfg;
        let f_px = env.camera.params().focal_length_px;
        let area_px2 = f64::from(env.camera.width_px()) * f64::from(env.camera.height_px());
        let rho = self.field.len() as f64 / area_px2;
        self.used.clear();
        self.v_cam.clear();
        self.v_icrs.clear();
        self.sigma_rad.clear();
        for k in 0..self.stars.len() {
            let s = &self.stars[k];
            if !s.matched {
                continue;
            }
            let Ok(ray) = env.camera.pixel_to_ray(s.measured_px) else {
                self.stars[k].matched = false;
                continue;
            };
            self.used.push(k);
            self.v_cam.push(ray);
            self.v_icrs.push(env.catalog.v_icrs()[s.catalog_index]);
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
            return Ok(Solved { estimate: est, rms_rad, chi2 });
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

    /// The running flux of `catalog_index`, DN (`None` when not tracked).
    fn running_flux(&self, catalog_index: usize) -> Option<f64> {
        self.flux.binary_search_by(|r| r.catalog_index.cmp(&catalog_index)).ok().map(|i| self.flux[i].flux_dn)
    }

    /// Step 7's flux records: each matched star's running flux (0.7 old + 0.3 new), and the magnitude law of the
    /// matched population, for the next frame's flux gate.
    pub(super) fn update_flux_records(&mut self, catalog: &Catalog) {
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
            let mag = f64::from(catalog.mag_v()[s.catalog_index]);
            self.law.push(f * 10f64.powf(0.4 * mag));
        }
        self.flux_next.sort_unstable_by_key(|r| r.catalog_index);
        self.law.sort_unstable_by(f64::total_cmp);
        std::mem::swap(&mut self.flux, &mut self.flux_next);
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
