//! Detection against the simulator's truth (issues 10-11): are the reported per-star centroid sigmas honest
//! when every noise source is on and hot pixels / cosmic-ray hits sit beside faint stars; do clipped,
//! quantised 8-bit backgrounds still give stars; do bad columns and a saturated star's fragments stay out of
//! the star list.
//!
//! The statistics are printed (`cargo test -p startrack-sim --test detect_sigma -- --nocapture`) and the
//! figures in `docs/detection.md` come from these runs.

#![allow(clippy::expect_used, clippy::unwrap_used, clippy::too_many_arguments)]

use startrack::detect::centroid::{CentroidOptions, Method};
use startrack::detect::image::Frame;
use startrack::detect::{DetectConfig, Detections, Detector, FrameStatus, RejectReason};
use startrack_sim::{GaussianPsf, RenderOptions, Sensor, SensorParams, Simulator, Star};

/// SplitMix64 in [0, 1): deterministic scene layout without a dependency.
fn unit(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

const W: usize = 512;
const PSF_SIGMA_PX: f64 = 1.2;

/// Well-separated stars (>= 24 px apart, 16 px from the edges), electrons log-uniform in `[lo, hi]`.
fn scene(n: usize, lo: f64, hi: f64, seed: u64) -> Vec<Star> {
    let mut s = seed;
    let mut out: Vec<Star> = Vec::new();
    while out.len() < n {
        let x = 16.0 + unit(&mut s) * (W as f64 - 32.0);
        let y = 16.0 + unit(&mut s) * (W as f64 - 32.0);
        let e = lo * (hi / lo).powf(unit(&mut s));
        if out.iter().all(|t| (t.x_px - x).hypot(t.y_px - y) >= 24.0) {
            out.push(Star::new(out.len() as u64, x, y, e));
        }
    }
    out
}

/// Adds a defect beside some faint stars of `stars` (DN added to the frame, clipped to the ADC range):
/// `kind % 3 == 0` a hot pixel, `== 1` a short cosmic-ray track (2-3 px), `== 2` nothing. The defect lies
/// 2-4 px from the star, 5-60 noise sigmas bright per pixel.
fn add_defects(dn: &mut [u16], stars: &[Star], sigma_dn: f64, seed: u64) {
    let mut s = seed;
    for (k, st) in stars.iter().enumerate() {
        if st.electrons > 8000.0 {
            continue;
        }
        let kind = (k as u64 + seed) % 3;
        if kind == 2 {
            continue;
        }
        let ang = unit(&mut s) * std::f64::consts::TAU;
        let r = 2.0 + 2.0 * unit(&mut s);
        let amp = sigma_dn * (5.0 + 55.0 * unit(&mut s));
        let (cx, cy) = (st.x_px + r * ang.cos(), st.y_px + r * ang.sin());
        let n = if kind == 0 { 1 } else { 2 + (unit(&mut s) * 2.0) as usize };
        let dir = unit(&mut s) * std::f64::consts::TAU;
        for t in 0..n {
            let (x, y) = (cx + t as f64 * dir.cos(), cy + t as f64 * dir.sin());
            let (i, j) = (x.floor() as usize, y.floor() as usize);
            if i < W && j < W {
                let v = f64::from(dn[j * W + i]) + amp;
                dn[j * W + i] = v.min(4095.0) as u16;
            }
        }
    }
}

#[derive(Debug, Default)]
struct Stats {
    zx: Vec<f64>,
    zy: Vec<f64>,
    /// `(electrons, zx, zy)` per matched star.
    per_star: Vec<(f64, f64, f64)>,
    n_matched: usize,
    n_truth: usize,
    n_bad_confident: usize,
    n_flagged: usize,
    worst_err: f64,
}

impl Stats {
    fn rms(v: &[f64]) -> f64 {
        (v.iter().map(|z| z * z).sum::<f64>() / v.len().max(1) as f64).sqrt()
    }
    fn report(&self, label: &str) {
        eprintln!(
            "{label}: {} of {} stars matched; RMS(err/sigma) x {:.3} y {:.3}; |z|>5: {}; err>1px with sigma<0.1px: {}; \
             flagged {} ; worst err {:.3} px",
            self.n_matched,
            self.n_truth,
            Self::rms(&self.zx),
            Self::rms(&self.zy),
            self.zx.iter().chain(&self.zy).filter(|z| z.abs() > 5.0).count(),
            self.n_bad_confident,
            self.n_flagged,
            self.worst_err
        );
        for (lo, hi) in [(0.0, 3000.0), (3000.0, 10_000.0), (10_000.0, 1e12)] {
            let z: Vec<f64> = self.per_star.iter().filter(|p| p.0 >= lo && p.0 < hi).flat_map(|p| [p.1, p.2]).collect();
            eprintln!("    {lo:>6.0}-{hi:<6.0} e-: {} values, RMS(err/sigma) {:.3}", z.len(), Self::rms(&z));
        }
    }
}

/// Matches every truth star to the nearest detection within 4 px and accumulates the normalised errors.
fn accumulate(st: &mut Stats, det: &Detections, truth: &[startrack_sim::StarTruth]) {
    for t in truth {
        st.n_truth += 1;
        let best =
            det.stars.iter().map(|s| ((s.x_px - t.x_px).hypot(s.y_px - t.y_px), s)).min_by(|a, b| a.0.total_cmp(&b.0));
        let Some((d, s)) = best else { continue };
        if d > 4.0 {
            continue;
        }
        st.n_matched += 1;
        let (ex, ey) = (s.x_px - t.x_px, s.y_px - t.y_px);
        st.zx.push(ex / s.sigma_x_px);
        st.zy.push(ey / s.sigma_y_px);
        st.per_star.push((t.electrons, ex / s.sigma_x_px, ey / s.sigma_y_px));
        st.worst_err = st.worst_err.max(d);
        if d > 1.0 && s.sigma_px < 0.1 {
            st.n_bad_confident += 1;
        }
        if s.flags != 0 {
            st.n_flagged += 1;
        }
        if std::env::var_os("DETECT_SIGMA_DEBUG").is_some() && (s.flags != 0 || d > 0.3) {
            eprintln!(
                "  e {:8.0} err ({:+.3}, {:+.3}) sigma ({:.3}, {:.3}) psf {:.2} flags {:#x} snr {:.0}",
                t.electrons, ex, ey, s.sigma_x_px, s.sigma_y_px, s.psf_sigma_px, s.flags, s.snr
            );
        }
    }
}

fn simulator(params: SensorParams) -> Simulator {
    let sensor = Sensor::new(params, W as u32, W as u32, 5).unwrap();
    Simulator::new(sensor, Box::new(GaussianPsf::new(PSF_SIGMA_PX).unwrap())).unwrap()
}

/// Error/sigma statistics over `n_frames` frames, with and without the gain, with and without defects.
fn sigma_statistics(n_frames: u64, method: Method, defects: bool, gain: Option<f64>) -> Stats {
    let params = SensorParams { cosmic_hits_per_frame: 5.0, hot_pixel_fraction: 2e-4, ..SensorParams::default() };
    let mut sim = simulator(params);
    let cfg = DetectConfig {
        centroid: CentroidOptions { method, ..Default::default() },
        gain_e_per_dn: gain,
        saturation_dn: Some(4095.0),
        ..Default::default()
    };
    let mut det = Detector::new(cfg).unwrap();
    let mut out = Detections::default();
    let mut st = Stats::default();
    for f in 0..n_frames {
        let stars = scene(30, 1200.0, 36_000.0, 1000 + f);
        let mut fr = sim.render(&stars, &RenderOptions::default(), 77 + f).unwrap();
        if defects {
            add_defects(&mut fr.dn, &stars, 10.4, 5 + f);
        }
        det.detect_into(&Frame::contiguous(&fr.dn, W, W).unwrap(), &mut out);
        assert_eq!(out.status, FrameStatus::Ok);
        accumulate(&mut st, &out, &fr.truth.stars);
    }
    st
}

#[test]
fn reported_sigmas_are_honest_with_every_noise_source_and_defects() {
    for method in [Method::Iwc, Method::Fit] {
        for gain in [None, Some(1.0)] {
            for defects in [false, true] {
                let st = sigma_statistics(12, method, defects, gain);
                let label = format!("{method:?} gain {gain:?} defects {defects}");
                st.report(&label);
                // Most stars are found (a defect on a faint star's peak can hide it: rejected as a hot pixel).
                assert!(st.n_matched * 100 >= st.n_truth * 90, "{label}: {} of {}", st.n_matched, st.n_truth);
                for (axis, z) in [("x", &st.zx), ("y", &st.zy)] {
                    let rms = Stats::rms(z);
                    assert!((0.8..=1.25).contains(&rms), "{label}: RMS(err/sigma) {axis} = {rms:.3}");
                }
                assert_eq!(st.n_bad_confident, 0, "{label}: stars off by > 1 px with sigma < 0.1 px");
            }
        }
    }
}

/// A dark-subtracted 8-bit frame: `mean_dn + N(0, noise_dn)` background plus stars (pixel-integrated
/// Gaussians from the simulator with an ideal sensor, gain 1 e-/DN, photon noise on), rounded to integers and
/// clipped at 0 and 255.
fn clipped_u8_frame(mean_dn: f64, noise_dn: f64, seed: u64) -> (Vec<u8>, Vec<startrack_sim::StarTruth>) {
    let params = SensorParams { adc_bits: 16, ..SensorParams::ideal() };
    let mut sim = simulator(params);
    let stars = scene(25, 150.0, 2000.0, 300 + seed);
    let fr = sim.render(&stars, &RenderOptions::default(), 900 + seed).unwrap();
    let mut s = seed.wrapping_mul(7919) + 1;
    let img = fr
        .dn
        .iter()
        .map(|&v| {
            // Box-Muller normal from the SplitMix stream.
            let (u1, u2) = (unit(&mut s).max(1e-300), unit(&mut s));
            let n = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            (f64::from(v) + mean_dn + noise_dn * n).round().clamp(0.0, 255.0) as u8
        })
        .collect();
    (img, fr.truth.stars)
}

#[test]
fn clipped_quantised_eight_bit_background_yields_stars() {
    for mean_dn in [0.0, 0.3, 0.6, 1.0] {
        for seed in 0..3u64 {
            let (img, truth) = clipped_u8_frame(mean_dn, 0.8, seed);
            let frame = Frame::contiguous(&img, W, W).unwrap();
            let n_ge4 = img.iter().filter(|&&v| v >= 4).count() as f64 / img.len() as f64;
            let mut old = Detector::new(DetectConfig { threshold_retries: 0, ..Default::default() }).unwrap();
            let d0 = old.detect(&frame);
            let mut det = Detector::new(DetectConfig::default()).unwrap();
            let d = det.detect(&frame);
            let found =
                truth.iter().filter(|t| d.stars.iter().any(|s| (s.x_px - t.x_px).hypot(s.y_px - t.y_px) < 1.0)).count();
            let false_pos = d
                .stars
                .iter()
                .filter(|s| truth.iter().all(|t| (s.x_px - t.x_px).hypot(s.y_px - t.y_px) >= 1.5))
                .count();
            eprintln!(
                "mean {mean_dn} seed {seed}: {:.2} % of pixels >= 4 DN; without retry: {} (sigma {:.3}, threshold {:.2}); \
                 now {} k {:.2} sigma {:.3} threshold {:.2}, {found}/{} stars found, {false_pos} false",
                100.0 * n_ge4,
                d0.status.name(),
                d0.sigma_dn,
                d0.threshold_dn,
                d.status.name(),
                d.k_sigma_used,
                d.sigma_dn,
                d.threshold_dn,
                truth.len()
            );
            assert_eq!(d.status, FrameStatus::Ok);
            assert!((0.7..1.0).contains(&d.sigma_dn), "noise estimate {} (truth 0.8 DN + rounding)", d.sigma_dn);
            assert!(found >= 23 && false_pos <= 3, "{found} found, {false_pos} false");
        }
    }
}

#[test]
fn a_threshold_that_trips_the_crossing_cap_is_raised_instead_of_giving_up() {
    // Dark frame noise given as 0.78 DN (threshold 3.9 DN), but 6 % of the pixels sit at 4 DN (a heavier
    // tail than the dark frame said): the 5-sigma scan trips the 5 % cap; the retry at 7.5 sigma does not.
    let (mut img, truth) = clipped_u8_frame(0.3, 0.8, 7);
    let mut s = 99u64;
    for v in img.iter_mut() {
        if *v < 4 && unit(&mut s) < 0.06 {
            *v = 4;
        }
    }
    let frame = Frame::contiguous(&img, W, W).unwrap();
    let base = DetectConfig { sigma_dn: Some(0.78), background_dn: Some(0.0), ..Default::default() };
    let d0 = Detector::new(DetectConfig { threshold_retries: 0, ..base }).unwrap().detect(&frame);
    assert_eq!(d0.status, FrameStatus::TooManyCrossings);
    let d = Detector::new(base).unwrap().detect(&frame);
    let found = truth.iter().filter(|t| d.stars.iter().any(|s| (s.x_px - t.x_px).hypot(s.y_px - t.y_px) < 1.0)).count();
    eprintln!(
        "retry: {} after {} retries, k {:.2}, {found}/{} found",
        d.status.name(),
        d.threshold_retries,
        d.k_sigma_used,
        truth.len()
    );
    assert_eq!(d.status, FrameStatus::Ok);
    assert_eq!(d.threshold_retries, 1);
    assert!((d.k_sigma_used - 7.5).abs() < 1e-12);
    assert!(found >= 20, "{found}");
}

#[test]
fn bad_columns_and_a_saturated_stars_fragments_stay_out_of_the_star_list() {
    let mut sim = simulator(SensorParams::default());
    let mut stars = scene(20, 3000.0, 30_000.0, 4242);
    // Keep the defect columns and the bright star's surroundings clear of the field stars.
    stars.retain(|s| {
        [100.0, 300.0, 400.0].iter().all(|c| (s.x_px - c).abs() > 12.0) && (s.x_px - 250.0).hypot(s.y_px - 250.0) > 40.0
    });
    let n_field = stars.len();
    stars.push(Star::new(999, 250.3, 250.6, 5e6)); // saturates a wide core (full well 20 000 e-, 12-bit)
    let mut fr = sim.render(&stars, &RenderOptions::default(), 5150).unwrap();
    let mut s = 31u64;
    for j in 0..W {
        // Column 100: +3 sigma level; column 300: 4x the noise; column 400: bright (+60 sigma).
        let p = &mut fr.dn[j * W + 100];
        *p = (f64::from(*p) + 31.0) as u16;
        let p = &mut fr.dn[j * W + 300];
        let n = (-2.0 * unit(&mut s).max(1e-300).ln()).sqrt() * (std::f64::consts::TAU * unit(&mut s)).cos();
        *p = (f64::from(*p) + 40.0 * n).clamp(0.0, 4095.0) as u16;
        let p = &mut fr.dn[j * W + 400];
        *p = (f64::from(*p) + 620.0).min(4095.0) as u16;
    }
    let cfg = DetectConfig { saturation_dn: Some(4095.0), ..Default::default() };
    let frame = Frame::contiguous(&fr.dn, W, W).unwrap();
    let off = Detector::new(DetectConfig { bad_line_min_candidates: None, ..cfg }).unwrap().detect(&frame);
    eprintln!(
        "without the bad-line test: {} stars, {} on the bad columns",
        off.stars.len(),
        off.stars.iter().filter(|s| [100.0, 300.0, 400.0].iter().any(|c| (s.x_px - c - 0.5).abs() < 2.0)).count()
    );
    let d = Detector::new(cfg).unwrap().detect(&frame);
    let on_bad_column =
        d.stars.iter().filter(|s| [100.0, 300.0, 400.0].iter().any(|c| (s.x_px - c - 0.5).abs() < 2.0)).count();
    let near_bright = d.stars.iter().filter(|s| (s.x_px - 250.3).hypot(s.y_px - 250.6) < 40.0).count();
    let found = fr.truth.stars[..n_field]
        .iter()
        .filter(|t| d.stars.iter().any(|s| (s.x_px - t.x_px).hypot(s.y_px - t.y_px) < 1.0))
        .count();
    let counts: Vec<(&str, u32)> = RejectReason::ALL
        .iter()
        .map(|r| (r.name(), d.rejected_counts[r.code() as usize]))
        .filter(|c| c.1 > 0)
        .collect();
    eprintln!(
        "bad columns: {} stars, {on_bad_column} on the bad columns, {near_bright} within 40 px of the saturated star, \
         {found}/{n_field} field stars found; rejected {counts:?}",
        d.stars.len()
    );
    assert_eq!(on_bad_column, 0);
    assert_eq!(near_bright, 1, "the saturated star once, no fragments");
    assert!(found + 1 >= n_field, "{found} of {n_field}");
    assert!(d.rejected_counts[RejectReason::BadColumn.code() as usize] > 0);
}
