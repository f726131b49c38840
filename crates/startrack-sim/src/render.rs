//! The renderer: stars (pixel positions with electrons) + a [`Sensor`] + a [`Psf`] -> a digitised [`Frame`]
//! with its [`Truth`].
//!
//! # Order of operations (one frame)
//!
//! 1. **Stars**, each in its own small stamp (never the full frame): the PSF, pixel-integrated, along the
//!    star's straight path during the exposure (sub-steps of at most `smear_substep_px`, equal time each),
//!    times the star's electrons and the pixel's PRNU factor, gives each stamp pixel's mean; photon noise
//!    draws its count (Poisson; see `noise.rs`). Counts from overlapping stamps add (a sum of independent
//!    Poisson variates is Poisson, so this is exact).
//! 2. **Cosmic-ray / proton hits**: `Poisson(rate * area * t + hits_per_frame)` events, uniform on the frame,
//!    charge exponential with mean `cosmic_mean_e`, spread by a 0.3 px Gaussian along a track of random
//!    direction and length uniform in `[0, cosmic_max_track_px]`; integer electrons, no shot noise.
//! 3. **Pixel pass** over the read-out pixels (all, or the windows): background photon + dark counts
//!    `Poisson(sky * t * PRNU + dark_i * t)` (DSNU and hot pixels are in `dark_i`), plus the counts of steps
//!    1-2; clip at `full_well_e`; read noise, bias, gain, rounding to DN, clipping to `[0, 2^bits - 1]`.
//!
//! # Determinism
//!
//! `seed` picks a ChaCha8 key; every star `k` draws from stream `2^62 + k`, the hits from stream 1 and every
//! row `r` from stream `2^61 + r`. Therefore the same seed gives identical bytes, adding a star changes no other
//! star's noise or the background's, and a window sees the same noise as a full-frame read of the same rows
//! only if it starts at column 0 (the draws of a row are consumed left to right). The fixed pattern comes from
//! the sensor's own seed.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Result, SimError};
use crate::noise::{BackgroundDnTables, inverse_normal_cdf, poisson, residual_is_zero, unit_f64, unit_from_u32};
use crate::psf::{GaussianPsf, Psf, Stamp};
use crate::sensor::{Background, FastBackground, NO_LEVEL, Sensor};
use crate::truth::{HitTruth, StarTruth, Truth};
use crate::window::{RowSpans, Window};

const HIT_STREAM: u64 = 1;
const ROW_STREAM: u64 = 1 << 61;
const STAR_STREAM: u64 = 1 << 62;

/// Spread (sigma, px) of the charge of a cosmic-ray hit around its track.
pub const HIT_SIGMA_PX: f64 = 0.3;
/// Longest star path during one exposure, px.
pub const MAX_SMEAR_PX: f64 = 10_000.0;
/// Largest expected number of cosmic-ray hits in one frame.
pub const MAX_HITS_PER_FRAME: f64 = 100_000.0;

/// One star to draw: where it is and how many electrons it brings over the exposure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Star {
    /// Caller's identifier, copied to the truth.
    pub id: u64,
    /// Position at the start of the exposure (or the whole exposure if not moving), px.
    pub x_px: f64,
    /// Position at the start of the exposure, px.
    pub y_px: f64,
    /// Mean photoelectrons over the exposure (from radiometry), before PRNU. Finite, in [0, 1e12].
    pub electrons: f64,
    /// Position at the end of the exposure if the star moves (motion smear), px. At most 10 000 px away.
    pub end_px: Option<[f64; 2]>,
}

impl Star {
    /// A star fixed at `(x_px, y_px)`.
    pub fn new(id: u64, x_px: f64, y_px: f64, electrons: f64) -> Self {
        Star { id, x_px, y_px, electrons, end_px: None }
    }

    /// The same star moving in a straight line from its position to `end_px` during the exposure.
    pub fn moving_to(self, end_px: [f64; 2]) -> Self {
        Star { end_px: Some(end_px), ..self }
    }
}

/// Per-frame switches that are not sensor properties.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Photon (shot) noise on stars, sky and dark current. Off: every pixel gets its mean charge (non-integer).
    pub shot_noise: bool,
    /// Also return the analogue image (electrons at the ADC input: clipped charge plus read noise), `f32`.
    pub keep_electrons: bool,
    /// Windowed readout: digitise only these rectangles (empty: the full frame).
    pub windows: Vec<Window>,
    /// Longest sub-step along a smear path, px (default 0.2: the smear's along-track variance is then off by
    /// at most `0.2^2 / 12 = 0.0033 px^2`; the centre is exact by symmetry). Finite, in [0.001, 10].
    pub smear_substep_px: f64,
    /// Mean above which Poisson draws use the normal approximation, electrons. >= 10 (may be +inf).
    pub poisson_normal_above_e: f64,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            shot_noise: true,
            keep_electrons: false,
            windows: Vec::new(),
            smear_substep_px: 0.2,
            poisson_normal_above_e: 1000.0,
        }
    }
}

impl RenderOptions {
    /// Checks the fields, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        let s = self.smear_substep_px;
        if !(s.is_finite() && (0.001..=10.0).contains(&s)) {
            return Err(SimError::invalid("smear_substep_px", s, "finite, >= 0.001 and <= 10"));
        }
        if !(self.poisson_normal_above_e >= 10.0) {
            return Err(SimError::invalid("poisson_normal_above_e", self.poisson_normal_above_e, ">= 10 (may be inf)"));
        }
        Ok(())
    }
}

/// One digitised frame with its truth.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frame {
    /// Width, px.
    pub width_px: usize,
    /// Height, px.
    pub height_px: usize,
    /// Digital numbers, row-major `height_px x width_px` (pixel `(col, row)` at `row * width_px + col`).
    pub dn: Vec<u16>,
    /// Electrons at the ADC input (clipped charge + read noise), row-major, if `keep_electrons`.
    pub electrons: Option<Vec<f32>>,
    /// Exact truth.
    pub truth: Truth,
}

impl Frame {
    /// DN of pixel `(col, row)`.
    pub fn dn_at(&self, col: usize, row: usize) -> u16 {
        self.dn[row * self.width_px + col]
    }
}

/// A sensor and a PSF with the scratch buffers for rendering frames; build once per Monte Carlo run.
#[derive(Debug)]
pub struct Simulator {
    sensor: Sensor,
    psf: Box<dyn Psf>,
    /// Per-pixel star and hit counts of the current frame; all zero between frames.
    star_e: Vec<f32>,
    /// Rectangles of `star_e` written this frame: `(x0, y0, width, height)`.
    dirty: Vec<(usize, usize, usize, usize)>,
    stamp: Stamp,
    spans: RowSpans,
    hit_psf: GaussianPsf,
    /// Random bytes of one row span.
    words: Vec<u8>,
}

impl Simulator {
    /// A simulator for `sensor` and `psf`.
    pub fn new(sensor: Sensor, psf: Box<dyn Psf>) -> Result<Self> {
        let n = sensor.width_px() * sensor.height_px();
        Ok(Simulator {
            sensor,
            psf,
            star_e: vec![0.0; n],
            dirty: Vec::new(),
            stamp: Stamp::new(),
            spans: RowSpans::default(),
            hit_psf: GaussianPsf::new(HIT_SIGMA_PX)?,
            words: Vec::new(),
        })
    }

    /// The sensor.
    pub fn sensor(&self) -> &Sensor {
        &self.sensor
    }

    /// The PSF.
    pub fn psf(&self) -> &dyn Psf {
        self.psf.as_ref()
    }

    /// Renders one frame from `seed`.
    pub fn render(&mut self, stars: &[Star], options: &RenderOptions, seed: u64) -> Result<Frame> {
        let mut frame = Frame::default();
        self.render_into(stars, options, seed, &mut frame)?;
        Ok(frame)
    }

    /// Renders one frame from `seed` into `frame`, reusing its buffers (no allocation after the first frame
    /// beyond the truth vectors' growth).
    pub fn render_into(&mut self, stars: &[Star], options: &RenderOptions, seed: u64, frame: &mut Frame) -> Result<()> {
        options.validate()?;
        validate_stars(stars)?;
        let (w, h) = (self.sensor.width_px(), self.sensor.height_px());
        self.spans.build(&options.windows, w, h)?;
        let p = *self.sensor.params();
        let area_cm2 = (w as f64 * p.pixel_pitch_um * 1e-4) * (h as f64 * p.pixel_pitch_um * 1e-4);
        let mean_hits = p.cosmic_rate_per_cm2_s * area_cm2 * p.exposure_s + p.cosmic_hits_per_frame;
        if !(mean_hits <= MAX_HITS_PER_FRAME) {
            return Err(SimError::invalid(
                "expected cosmic hits per frame (cosmic_rate_per_cm2_s * area * exposure_s + cosmic_hits_per_frame)",
                mean_hits,
                format!("<= {MAX_HITS_PER_FRAME}"),
            ));
        }

        let base = ChaCha8Rng::seed_from_u64(seed);
        frame.width_px = w;
        frame.height_px = h;
        frame.truth.stars.clear();
        frame.truth.hits.clear();
        frame.truth.hot_pixels.clear();
        frame.truth.hot_pixels.extend_from_slice(self.sensor.hot_pixels());

        self.draw_stars(stars, options, &base, &mut frame.truth.stars);
        if mean_hits > 0.0 {
            self.draw_hits(mean_hits, &base, &mut frame.truth.hits);
        }
        self.pixel_pass(options, &base, frame);

        // Restore the all-zero invariant of the star buffer.
        for &(x0, y0, sw, sh) in &self.dirty {
            for row in y0..y0 + sh {
                self.star_e[row * w + x0..row * w + x0 + sw].fill(0.0);
            }
        }
        self.dirty.clear();
        Ok(())
    }

    /// Step 1: star stamps with photon noise into `star_e`.
    #[inline(never)]
    fn draw_stars(&mut self, stars: &[Star], options: &RenderOptions, base: &ChaCha8Rng, truth: &mut Vec<StarTruth>) {
        let (w, h) = (self.sensor.width_px(), self.sensor.height_px());
        let radius = self.psf.support_radius_px();
        for (k, star) in stars.iter().enumerate() {
            let start = [star.x_px, star.y_px];
            let end = star.end_px.unwrap_or(start);
            let Some((x0, y0, sw, sh)) = clip_box(start, end, radius, w, h) else { continue };
            self.stamp.reset(x0 as i64, y0 as i64, sw, sh);
            let len = ((end[0] - start[0]).powi(2) + (end[1] - start[1]).powi(2)).sqrt();
            let steps = ((len / options.smear_substep_px).ceil() as usize).max(1);
            let wgt = 1.0 / steps as f64;
            for s in 0..steps {
                let f = (s as f64 + 0.5) * wgt;
                let c = [start[0] + f * (end[0] - start[0]), start[1] + f * (end[1] - start[1])];
                self.psf.accumulate(c[0], c[1], wgt, &mut self.stamp);
            }
            let fraction = self.stamp.sum();
            truth.push(StarTruth {
                id: star.id,
                x_px: 0.5 * (start[0] + end[0]),
                y_px: 0.5 * (start[1] + end[1]),
                electrons: star.electrons,
                electrons_in_frame: fraction * star.electrons,
                start_px: start,
                end_px: end,
            });
            let mut rng = base.clone();
            rng.set_stream(STAR_STREAM + k as u64);
            for j in 0..sh {
                for i in 0..sw {
                    let idx = (y0 + j) * w + x0 + i;
                    let mean = star.electrons * self.stamp.values[j * sw + i] * self.sensor.prnu_factor_at(idx);
                    let count =
                        if options.shot_noise { poisson(&mut rng, mean, options.poisson_normal_above_e) } else { mean };
                    self.star_e[idx] += count as f32;
                }
            }
            self.dirty.push((x0, y0, sw, sh));
        }
    }

    /// Step 2: cosmic-ray hits into `star_e`.
    #[inline(never)]
    fn draw_hits(&mut self, mean_hits: f64, base: &ChaCha8Rng, truth: &mut Vec<HitTruth>) {
        let (w, h) = (self.sensor.width_px(), self.sensor.height_px());
        let p = *self.sensor.params();
        let mut rng = base.clone();
        rng.set_stream(HIT_STREAM);
        let count = poisson(&mut rng, mean_hits, 1000.0) as usize;
        let radius = self.hit_psf.support_radius_px();
        for _ in 0..count {
            let cx = unit_f64(&mut rng) * w as f64;
            let cy = unit_f64(&mut rng) * h as f64;
            let charge = -p.cosmic_mean_e * unit_f64(&mut rng).ln();
            let len = unit_f64(&mut rng) * p.cosmic_max_track_px;
            let theta = std::f64::consts::TAU * unit_f64(&mut rng);
            let (dx, dy) = (0.5 * len * theta.cos(), 0.5 * len * theta.sin());
            let (start, end) = ([cx - dx, cy - dy], [cx + dx, cy + dy]);
            let mut hit = HitTruth { x_px: cx, y_px: cy, electrons: 0.0, length_px: len, n_pixels: 0 };
            if let Some((x0, y0, sw, sh)) = clip_box(start, end, radius, w, h) {
                self.stamp.reset(x0 as i64, y0 as i64, sw, sh);
                let steps = ((len / 0.1).ceil() as usize).max(1);
                let wgt = 1.0 / steps as f64;
                for s in 0..steps {
                    let f = (s as f64 + 0.5) * wgt;
                    self.hit_psf.accumulate(start[0] + f * 2.0 * dx, start[1] + f * 2.0 * dy, wgt, &mut self.stamp);
                }
                let (mut sx, mut sy) = (0.0, 0.0);
                for j in 0..sh {
                    for i in 0..sw {
                        let q = (charge * self.stamp.values[j * sw + i]).round();
                        if q > 0.0 {
                            self.star_e[(y0 + j) * w + x0 + i] += q as f32;
                            hit.electrons += q;
                            hit.n_pixels += 1;
                            sx += q * ((x0 + i) as f64 + 0.5);
                            sy += q * ((y0 + j) as f64 + 0.5);
                        }
                    }
                }
                if hit.electrons > 0.0 {
                    hit.x_px = sx / hit.electrons;
                    hit.y_px = sy / hit.electrons;
                }
                self.dirty.push((x0, y0, sw, sh));
            }
            truth.push(hit);
        }
    }

    /// Step 3: background counts, full well, read noise and digitisation of the read-out pixels.
    #[inline(never)]
    fn pixel_pass(&mut self, options: &RenderOptions, base: &ChaCha8Rng, frame: &mut Frame) {
        let (w, h) = (self.sensor.width_px(), self.sensor.height_px());
        let n = w * h;
        let full = self.spans.is_full(w);
        frame.dn.resize(n, 0);
        if !full {
            frame.dn.fill(0);
        }
        if options.keep_electrons {
            let e = frame.electrons.get_or_insert_with(Vec::new);
            e.resize(n, 0.0);
            if !full {
                e.fill(0.0);
            }
        } else {
            frame.electrons = None;
        }
        let p = *self.sensor.params();
        let ctx = PixelContext {
            full_well: p.full_well_e,
            sigma: p.read_noise_e,
            bias: p.bias_dn,
            inv_gain: 1.0 / p.gain_e_per_dn,
            dn_max: p.dn_max(),
            shot: options.shot_noise,
            normal_above: options.poisson_normal_above_e,
        };
        let sensor = &self.sensor;
        let (bg_uniform, bg_map) = match &sensor.background {
            Background::Uniform(v) => (f64::from(*v), None),
            Background::Map(m) => (0.0, Some(m.as_slice())),
        };
        for row in 0..h {
            let mut rng = base.clone();
            rng.set_stream(ROW_STREAM + row as u64);
            for &(c0, c1) in self.spans.row(row) {
                let (a, b) = (row * w + c0, row * w + c1);
                let star = &self.star_e[a..b];
                let dn = &mut frame.dn[a..b];
                let bg = bg_map.map(|m| &m[a..b]);
                let el = frame.electrons.as_mut().map(|e| &mut e[a..b]);
                ctx.run(sensor, &mut rng, &mut self.words, bg_uniform, bg, a, star, dn, el);
            }
        }
    }
}

/// Constants of the pixel pass.
struct PixelContext {
    full_well: f64,
    sigma: f64,
    bias: f64,
    inv_gain: f64,
    dn_max: f64,
    shot: bool,
    normal_above: f64,
}

impl PixelContext {
    #[inline]
    fn digitise(&self, e: f64) -> u16 {
        // For x >= 0, truncation (`as`, which also saturates and maps NaN to 0) is floor.
        let x = self.bias + e * self.inv_gain + 0.5;
        if x > 0.0 { (x.min(self.dn_max) as u32) as u16 } else { 0 }
    }

    /// One pixel by the general path: background count (tables or general sampler), plus the star/hit count,
    /// full well, readout. Returns the DN and the analogue value (electrons at the ADC input).
    #[inline]
    fn general(&self, sensor: &Sensor, rng: &mut ChaCha8Rng, bits: u64, lam: f64, star_e: f32) -> (u16, f64) {
        let (u1, u3) = (bits as u32, (bits >> 32) as u32);
        let mut n = if self.shot {
            match sensor.levels.as_ref().and_then(|l| l.sample(lam, u1, rng)) {
                Some(k) => k,
                None => poisson(rng, lam, self.normal_above),
            }
        } else {
            lam
        };
        n += f64::from(star_e);
        if n > self.full_well {
            n = self.full_well;
        }
        if self.sigma > 0.0 {
            let table = sensor.readout.as_ref().and_then(|t| t.sample(n, u3));
            // The analogue value uses the same uniform as the table, so DN and electrons agree.
            let e = n + self.sigma * inverse_normal_cdf(unit_from_u32(u3));
            (table.unwrap_or_else(|| self.digitise(e)), e)
        } else {
            (self.digitise(n), n)
        }
    }

    /// One background-only pixel on the fast path, given its level `j` and zero threshold.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn fast(
        &self,
        sensor: &Sensor,
        combined: &BackgroundDnTables,
        rng: &mut ChaCha8Rng,
        bits: u64,
        lam: f64,
        j: u16,
        zero_threshold: u32,
    ) -> u16 {
        let (u, u2) = (bits as u32, (bits >> 32) as u32);
        if u2 < zero_threshold {
            return combined.sample(j as usize, u);
        }
        self.fast_residual(sensor, rng, lam, j, u, u2)
    }

    /// The rare (< 5 %) case of [`PixelContext::fast`]: the residual count is >= 1.
    #[inline(never)]
    fn fast_residual(&self, sensor: &Sensor, rng: &mut ChaCha8Rng, lam: f64, j: u16, u: u32, u2: u32) -> u16 {
        let Some(lv) = sensor.levels.as_ref() else { return 0 };
        let r = lam - lv.level_mean(j as usize);
        let (_, extra) = residual_is_zero(r, u2);
        let n = (lv.sample_level(j as usize, u) + extra).min(self.full_well);
        let u3 = rng.next_u32();
        match sensor.readout.as_ref().and_then(|t| t.sample(n, u3)) {
            Some(d) => d,
            None => self.digitise(n + self.sigma * inverse_normal_cdf(unit_from_u32(u3))),
        }
    }

    /// One span of one row: `star`, `dn` (and `el`) are the span's pixels, `offset` the index of its first pixel
    /// in the frame. Each pixel's first 64 random bits come from `words`, filled in bulk from `rng` (which breaks
    /// the generator's per-call dependency chain); rarer draws continue from `rng`.
    #[allow(clippy::too_many_arguments)]
    fn run(
        &self,
        sensor: &Sensor,
        rng: &mut ChaCha8Rng,
        words: &mut Vec<u8>,
        bg_uniform: f64,
        bg: Option<&[f32]>,
        offset: usize,
        star: &[f32],
        dn: &mut [u16],
        el: Option<&mut [f32]>,
    ) {
        let n = star.len();
        let need_bits = self.shot || self.sigma > 0.0;
        words.clear();
        words.resize(if need_bits { 8 * n } else { 0 }, 0);
        rng.fill_bytes(words);
        let bits_at = |i: usize| -> u64 {
            match words.get(8 * i..8 * i + 8) {
                Some(c) => u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]),
                None => 0,
            }
        };
        let lam_at = |i: usize| bg.map_or(bg_uniform, |b| f64::from(b[i]));
        if !need_bits && el.is_none() {
            // Noise-free: mean charge, full well, ADC.
            for i in 0..n {
                dn[i] = self.digitise((lam_at(i) + f64::from(star[i])).min(self.full_well));
            }
            return;
        }
        if let Some(el) = el {
            for i in 0..n {
                let (d, e) = self.general(sensor, rng, bits_at(i), lam_at(i), star[i]);
                dn[i] = d;
                el[i] = e as f32;
            }
            return;
        }
        // Fast path for background-only pixels (no star or hit charge): one combined table lookup.
        let fast = match (sensor.background_dn.as_ref(), sensor.fast_background.as_ref()) {
            (Some(c), Some(f)) if self.shot && self.sigma > 0.0 => Some((c, f)),
            _ => None,
        };
        match fast {
            Some((combined, FastBackground::Uniform { level, zero_threshold })) if *level != NO_LEVEL => {
                for i in 0..n {
                    let bits = bits_at(i);
                    dn[i] = if star[i] == 0.0 {
                        self.fast(sensor, combined, rng, bits, bg_uniform, *level, *zero_threshold)
                    } else {
                        self.general(sensor, rng, bits, bg_uniform, star[i]).0
                    };
                }
            }
            Some((combined, FastBackground::Map { level, zero_threshold })) => {
                let (level, zero_threshold) = (&level[offset..offset + n], &zero_threshold[offset..offset + n]);
                for i in 0..n {
                    let bits = bits_at(i);
                    dn[i] = if star[i] == 0.0 && level[i] != NO_LEVEL {
                        self.fast(sensor, combined, rng, bits, lam_at(i), level[i], zero_threshold[i])
                    } else {
                        self.general(sensor, rng, bits, lam_at(i), star[i]).0
                    };
                }
            }
            _ => {
                for i in 0..n {
                    dn[i] = self.general(sensor, rng, bits_at(i), lam_at(i), star[i]).0;
                }
            }
        }
    }
}

/// The frame rectangle `(x0, y0, width, height)` covering the path `start -> end` widened by `radius`, or `None`
/// if it misses the frame.
fn clip_box(start: [f64; 2], end: [f64; 2], radius: f64, w: usize, h: usize) -> Option<(usize, usize, usize, usize)> {
    let xa = (start[0].min(end[0]) - radius).floor().max(0.0);
    let xb = ((start[0].max(end[0]) + radius).floor() + 1.0).min(w as f64);
    let ya = (start[1].min(end[1]) - radius).floor().max(0.0);
    let yb = ((start[1].max(end[1]) + radius).floor() + 1.0).min(h as f64);
    if !(xb > xa && yb > ya) {
        return None;
    }
    Some((xa as usize, ya as usize, (xb - xa) as usize, (yb - ya) as usize))
}

fn validate_stars(stars: &[Star]) -> Result<()> {
    for (k, s) in stars.iter().enumerate() {
        if !s.x_px.is_finite() {
            return Err(SimError::invalid(format!("stars[{k}].x_px"), s.x_px, "finite"));
        }
        if !s.y_px.is_finite() {
            return Err(SimError::invalid(format!("stars[{k}].y_px"), s.y_px, "finite"));
        }
        if !(s.electrons.is_finite() && (0.0..=1e12).contains(&s.electrons)) {
            return Err(SimError::invalid(format!("stars[{k}].electrons"), s.electrons, "finite, >= 0 and <= 1e12"));
        }
        if let Some(e) = s.end_px {
            if !(e[0].is_finite() && e[1].is_finite()) {
                return Err(SimError::invalid(format!("stars[{k}].end_px"), format!("{e:?}"), "finite"));
            }
            let len = ((e[0] - s.x_px).powi(2) + (e[1] - s.y_px).powi(2)).sqrt();
            if len > MAX_SMEAR_PX {
                return Err(SimError::invalid(
                    format!("stars[{k}] smear length (px)"),
                    len,
                    format!("<= {MAX_SMEAR_PX}"),
                ));
            }
        }
    }
    Ok(())
}
