//! Detection and centroiding against analytic truth: star stamps rendered here (pixel-integrated Gaussian via
//! `erf`, independent of the crate's own PSF code), with seeded noise.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::too_many_arguments)]

use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};
use startrack::detect::centroid::{CentroidOptions, Method};
use startrack::detect::image::Frame;
use startrack::detect::{
    DetectConfig, Detector, FLAG_BAD_PIXELS, FLAG_EDGE, FLAG_ELONGATED, FLAG_SATURATED, FrameStatus, RejectReason,
    Window, WindowStatus,
};

/// Fraction of a 1-D Gaussian in `[e0, e1]` (test-side implementation).
fn frac(e0: f64, e1: f64, mu: f64, s: f64) -> f64 {
    let k = 1.0 / (s * std::f64::consts::SQRT_2);
    0.5 * (libm::erf((e1 - mu) * k) - libm::erf((e0 - mu) * k))
}

#[derive(Clone, Copy, Debug)]
struct TrueStar {
    x: f64,
    y: f64,
    flux: f64,
    sigma: f64,
}

/// Noise-free image (float DN): background + stars (each rendered within +-8 sigma).
fn render(w: usize, h: usize, bg: f64, stars: &[TrueStar]) -> Vec<f64> {
    let mut img = vec![bg; w * h];
    for s in stars {
        let r = (8.0 * s.sigma).ceil() as i64 + 1;
        let (ci, cj) = (s.x.floor() as i64, s.y.floor() as i64);
        for j in (cj - r).max(0)..(cj + r + 1).min(h as i64) {
            let fy = frac(j as f64, j as f64 + 1.0, s.y, s.sigma);
            for i in (ci - r).max(0)..(ci + r + 1).min(w as i64) {
                let fx = frac(i as f64, i as f64 + 1.0, s.x, s.sigma);
                img[j as usize * w + i as usize] += s.flux * fx * fy;
            }
        }
    }
    img
}

/// Poisson (gain 1) plus Gaussian read noise, rounded and clipped to u16.
fn noisy_u16(img: &[f64], read_noise: f64, seed: u64) -> Vec<u16> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let rn = Normal::new(0.0, read_noise).unwrap();
    img.iter()
        .map(|&m| {
            let p = if m > 0.0 { Poisson::new(m).unwrap().sample(&mut rng) } else { 0.0 };
            (p + rn.sample(&mut rng)).round().clamp(0.0, 65535.0) as u16
        })
        .collect()
}

/// Random well-separated stars.
fn random_stars(
    n: usize,
    w: usize,
    h: usize,
    sigma: f64,
    flux: (f64, f64),
    margin: f64,
    min_sep: f64,
    seed: u64,
) -> Vec<TrueStar> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out: Vec<TrueStar> = Vec::new();
    while out.len() < n {
        let x = rng.random_range(margin..w as f64 - margin);
        let y = rng.random_range(margin..h as f64 - margin);
        if out.iter().all(|s| (s.x - x).hypot(s.y - y) >= min_sep) {
            let f = flux.0 * (flux.1 / flux.0).powf(rng.random_range(0.0..1.0));
            out.push(TrueStar { x, y, flux: f, sigma });
        }
    }
    out
}

fn cfg(method: Method) -> DetectConfig {
    DetectConfig { centroid: CentroidOptions { method, ..Default::default() }, ..Default::default() }
}

#[test]
fn every_star_found_exactly_once_without_false_detections() {
    let (w, h) = (320, 240);
    let truth = random_stars(25, w, h, 1.0, (3e3, 1e5), 8.0, 12.0, 1);
    let img = noisy_u16(&render(w, h, 200.0, &truth), 5.0, 2);
    let frame = Frame::contiguous(&img, w, h).unwrap();
    for method in [Method::Roi, Method::Iwc, Method::Fit] {
        let mut det = Detector::new(cfg(method)).unwrap();
        let d = det.detect(&frame);
        assert_eq!(d.status, FrameStatus::Ok);
        assert_eq!(d.stars.len(), truth.len(), "{method:?}: {} stars, rejected {:?}", d.stars.len(), d.rejected);
        for t in &truth {
            let n = d.stars.iter().filter(|s| (s.x_px - t.x).hypot(s.y_px - t.y) < 1.0).count();
            assert_eq!(n, 1, "{method:?}: star at ({:.2}, {:.2}) matched {n} times", t.x, t.y);
        }
        // Noise estimate: Poisson(200) + read 5 -> sqrt(225) = 15 DN.
        assert!((d.sigma_dn - 15.0).abs() < 1.0, "sigma {}", d.sigma_dn);
        assert!((d.background_dn - 200.0).abs() < 1.5, "bg {}", d.background_dn);
    }
}

#[test]
fn brightest_first_and_max_stars_keeps_the_brightest() {
    let (w, h) = (256, 256);
    let truth = random_stars(30, w, h, 1.2, (2e3, 2e5), 8.0, 14.0, 3);
    let img = noisy_u16(&render(w, h, 100.0, &truth), 3.0, 4);
    let frame = Frame::contiguous(&img, w, h).unwrap();
    let mut det = Detector::new(DetectConfig { max_stars: 10, ..cfg(Method::Fit) }).unwrap();
    let d = det.detect(&frame);
    assert_eq!(d.stars.len(), 10);
    assert!(d.stars.windows(2).all(|p| p[0].flux_dn >= p[1].flux_dn));
    let mut by_flux = truth.clone();
    by_flux.sort_by(|a, b| b.flux.total_cmp(&a.flux));
    for (s, t) in d.stars.iter().zip(&by_flux) {
        assert!((s.x_px - t.x).hypot(s.y_px - t.y) < 0.1, "{s:?} vs {t:?}");
        assert!((s.flux_dn / t.flux - 1.0).abs() < 0.05, "flux {} vs {}", s.flux_dn, t.flux);
    }
}

#[test]
fn detect_more_equals_a_fresh_detection_with_more_stars() {
    // 150 stars and hot pixels: a 4-star detection measures 24 candidates and leaves the rest unmeasured; asking
    // the same detector for more stars of the same frame must give exactly a fresh detection with that many.
    let (w, h) = (400, 400);
    let truth = random_stars(150, w, h, 1.1, (1e3, 1e5), 6.0, 9.0, 21);
    let mut img = noisy_u16(&render(w, h, 100.0, &truth), 4.0, 22);
    for k in 0..40 {
        img[(37 * k + 11) % h * w + (53 * k + 7) % w] = 3000;
    }
    let frame = Frame::contiguous(&img, w, h).unwrap();
    let base = DetectConfig { max_stars: 4, ..cfg(Method::Iwc) };
    let mut det = Detector::new(base).unwrap();
    let first = det.detect(&frame);
    assert!(first.n_unmeasured > 0, "the test needs unmeasured candidates");
    for more in [4, 30, 1000] {
        let mut again = startrack::detect::Detections::default();
        det.detect_more_into(&frame, more, &mut again);
        let fresh = Detector::new(DetectConfig { max_stars: more, ..base }).unwrap().detect(&frame);
        assert_eq!(format!("{again:?}"), format!("{fresh:?}"), "max_stars {more}"); // NaN fields: Debug text
    }
    // A new frame after that is detected from scratch, not from the memo.
    let other = noisy_u16(&render(w, h, 100.0, &truth[..20]), 4.0, 23);
    let other = Frame::contiguous(&other, w, h).unwrap();
    let mut again = startrack::detect::Detections::default();
    det.detect_into(&other, &mut again);
    let fresh = Detector::new(base).unwrap().detect(&other);
    assert_eq!(format!("{again:?}"), format!("{fresh:?}"));
    // Another size: detected from scratch with the asked number of stars.
    let small = Frame::contiguous(&img[..w * 100], w, 100).unwrap();
    det.detect_more_into(&small, 50, &mut again);
    let fresh = Detector::new(DetectConfig { max_stars: 50, ..base }).unwrap().detect(&small);
    assert_eq!(format!("{again:?}"), format!("{fresh:?}"));
}

/// Noise-free stamp errors over a grid of sub-pixel phases; returns the largest error, pixels.
fn max_noise_free_error(method: Method, sigma: f64, roi: usize, psf_known: bool) -> f64 {
    let (w, h) = (31, 31);
    let opts = CentroidOptions { method, psf_sigma_px: psf_known.then_some(sigma), fit_background: true };
    let mut det =
        Detector::new(DetectConfig { centroid: opts, roi_px: roi, sigma_dn: Some(1.0), ..Default::default() }).unwrap();
    let mut worst: f64 = 0.0;
    for a in 0..7 {
        for b in 0..7 {
            let t = TrueStar { x: 15.0 + a as f64 / 7.0 + 0.03, y: 15.0 + b as f64 / 7.0 + 0.05, flux: 1e5, sigma };
            let img = render(w, h, 50.0, &[t]);
            let d = det.detect(&Frame::contiguous(&img, w, h).unwrap());
            assert_eq!(d.stars.len(), 1, "{method:?} sigma {sigma}: {d:?}");
            let s = d.stars[0];
            worst = worst.max((s.x_px - t.x).abs()).max((s.y_px - t.y).abs());
        }
    }
    worst
}

#[test]
fn noise_free_centroids_are_accurate() {
    for sigma in [0.7, 1.0, 1.5] {
        let roi = if sigma > 1.2 { 11 } else { 9 };
        let iwc = max_noise_free_error(Method::Iwc, sigma, roi, false);
        let iwc_known = max_noise_free_error(Method::Iwc, sigma, roi, true);
        let fit = max_noise_free_error(Method::Fit, sigma, roi, false);
        let roi_err = max_noise_free_error(Method::Roi, sigma, roi, false);
        eprintln!("sigma {sigma}: iwc {iwc:.2e} iwc(known psf) {iwc_known:.2e} fit {fit:.2e} roi {roi_err:.2e}");
        assert!(iwc < 0.01, "iwc sigma {sigma}: {iwc}");
        assert!(iwc_known < 0.01, "iwc known psf sigma {sigma}: {iwc_known}");
        assert!(fit < 1e-4, "fit sigma {sigma}: {fit}");
        assert!(roi_err < 0.05, "roi sigma {sigma}: {roi_err}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]
    #[test]
    fn fit_and_iwc_recover_any_position(x in 10.0f64..12.0, y in 10.0f64..12.0, sigma in 0.7f64..1.6, flux in 1e3f64..1e6) {
        let (w, h) = (23, 23);
        let t = TrueStar { x, y, flux, sigma };
        let img: Vec<f32> = render(w, h, 20.0, &[t]).iter().map(|&v| v as f32).collect();
        let frame = Frame::contiguous(&img, w, h).unwrap();
        for method in [Method::Iwc, Method::Fit] {
            let mut det = Detector::new(DetectConfig { roi_px: 11, sigma_dn: Some(0.5), ..cfg(method) }).unwrap();
            let d = det.detect(&frame);
            prop_assert_eq!(d.stars.len(), 1);
            let s = d.stars[0];
            prop_assert!((s.x_px - x).abs() < 0.01 && (s.y_px - y).abs() < 0.01, "{:?} {:?} vs {} {}", method, s, x, y);
            if method == Method::Fit {
                prop_assert!((s.flux_dn / flux - 1.0).abs() < 1e-3);
                prop_assert!((s.psf_sigma_px - sigma).abs() < 1e-3);
            }
        }
    }

    #[test]
    fn detection_is_invariant_to_pixel_type(seed in 0u64..1000) {
        let (w, h) = (96, 80);
        let truth = random_stars(6, w, h, 1.0, (3e3, 3e4), 8.0, 12.0, seed);
        let img = noisy_u16(&render(w, h, 100.0, &truth), 3.0, seed + 1);
        let as_f32: Vec<f32> = img.iter().map(|&v| f32::from(v)).collect();
        let mut det = Detector::new(cfg(Method::Iwc)).unwrap();
        let a = det.detect(&Frame::contiguous(&img, w, h).unwrap());
        let b = det.detect(&Frame::contiguous(&as_f32, w, h).unwrap());
        prop_assert_eq!(a.stars.len(), b.stars.len());
        for (s, t) in a.stars.iter().zip(&b.stars) {
            prop_assert!((s.x_px - t.x_px).abs() < 1e-9 && (s.y_px - t.y_px).abs() < 1e-9);
        }
    }
}

#[test]
fn hot_pixels_and_cosmic_rays_are_rejected() {
    let (w, h) = (128, 128);
    let truth = random_stars(5, w, h, 1.0, (5e3, 5e4), 10.0, 20.0, 7);
    let mut img = noisy_u16(&render(w, h, 100.0, &truth), 3.0, 8);
    // Hot pixels well away from stars.
    let hot = [(5usize, 100usize, 3000u16), (120, 6, 800), (64, 3, 60000)];
    for &(i, j, v) in &hot {
        img[j * w + i] = v;
    }
    // Cosmic-ray tracks: diagonal and along a row, one pixel wide.
    for k in 0..6 {
        img[(110 - k) * w + 20 + k] = 4000;
        img[120 * w + 90 + k] = 2500;
    }
    let frame = Frame::contiguous(&img, w, h).unwrap();
    let mut det = Detector::new(cfg(Method::Iwc)).unwrap();
    let d = det.detect(&frame);
    assert_eq!(d.stars.len(), truth.len(), "stars {:?}\nrejected {:?}", d.stars, d.rejected);
    for &(i, j, _) in &hot {
        assert!(
            d.rejected
                .iter()
                .any(|r| r.reason == RejectReason::HotPixel && r.x_px == i as f64 + 0.5 && r.y_px == j as f64 + 0.5)
        );
    }
    assert_eq!(d.rejected_counts[RejectReason::HotPixel.code() as usize], 3);
    assert_eq!(d.rejected_counts[RejectReason::CosmicRay.code() as usize], 2, "{:?}", d.rejected);
}

#[test]
fn sharp_but_real_psf_is_kept() {
    // sigma 0.45 px (sharper than most trackers): above the default 0.4 px limit, so kept.
    let (w, h) = (64, 64);
    let truth = vec![
        TrueStar { x: 20.5, y: 30.5, flux: 2e4, sigma: 0.45 },
        TrueStar { x: 40.9, y: 20.1, flux: 5e3, sigma: 0.45 },
    ];
    let img = noisy_u16(&render(w, h, 100.0, &truth), 3.0, 9);
    let d = Detector::new(cfg(Method::Iwc)).unwrap().detect(&Frame::contiguous(&img, w, h).unwrap());
    assert_eq!(d.stars.len(), 2, "{d:?}");
}

#[test]
fn saturated_stars_are_flagged_and_kept() {
    let (w, h) = (64, 64);
    let truth =
        [TrueStar { x: 30.3, y: 30.6, flux: 4e6, sigma: 1.2 }, TrueStar { x: 10.5, y: 50.5, flux: 5e3, sigma: 1.2 }];
    let img = noisy_u16(&render(w, h, 100.0, &truth), 3.0, 10);
    let d = Detector::new(cfg(Method::Iwc)).unwrap().detect(&Frame::contiguous(&img, w, h).unwrap());
    assert_eq!(d.stars.len(), 2);
    assert!(d.stars[0].flags & FLAG_SATURATED != 0);
    assert!(d.stars[1].flags & FLAG_SATURATED == 0);
    assert!((d.stars[0].x_px - 30.3).abs() < 0.2 && (d.stars[0].y_px - 30.6).abs() < 0.2, "{:?}", d.stars[0]);
    // A lower configured saturation level flags the faint one too.
    let c = DetectConfig { saturation_dn: Some(150.0), ..cfg(Method::Iwc) };
    let d = Detector::new(c).unwrap().detect(&Frame::contiguous(&img, w, h).unwrap());
    assert!(d.stars.iter().all(|s| s.flags & FLAG_SATURATED != 0));
}

#[test]
fn streaks_are_flagged_or_rejected() {
    let (w, h) = (96, 96);
    // A trail: 40 point stars along a line (a satellite or smear), plus one round star.
    let mut stars: Vec<TrueStar> = (0..40)
        .map(|k| TrueStar { x: 20.0 + k as f64 * 0.6, y: 30.0 + k as f64 * 0.3, flux: 800.0, sigma: 1.0 })
        .collect();
    stars.push(TrueStar { x: 70.2, y: 70.7, flux: 2e4, sigma: 1.0 });
    let img = noisy_u16(&render(w, h, 100.0, &stars), 3.0, 11);
    let frame = Frame::contiguous(&img, w, h).unwrap();
    let d = Detector::new(cfg(Method::Iwc)).unwrap().detect(&frame);
    assert_eq!(d.stars.len(), 2, "{:?}", d.stars);
    let streak = d.stars.iter().find(|s| s.flags & FLAG_ELONGATED != 0).expect("a flagged streak");
    assert!(streak.elongation > 4.0);
    let round = d.stars.iter().find(|s| s.flags & FLAG_ELONGATED == 0).expect("a round star");
    assert!((round.x_px - 70.2).abs() < 0.05);
    let d = Detector::new(DetectConfig { reject_streaks: true, ..cfg(Method::Iwc) }).unwrap().detect(&frame);
    assert_eq!(d.stars.len(), 1);
    assert_eq!(d.rejected_counts[RejectReason::Streak.code() as usize], 1);
}

#[test]
fn windowed_mode_reads_only_its_windows() {
    let (w, h) = (200, 150);
    let truth = random_stars(12, w, h, 1.1, (3e3, 5e4), 10.0, 20.0, 12);
    let clean: Vec<f32> = noisy_u16(&render(w, h, 100.0, &truth), 3.0, 13).iter().map(|&v| f32::from(v)).collect();
    // Windows around predicted positions (truth + 0.7 px error), 9 x 9, one half off the frame, one outside.
    let mut windows: Vec<Window> = truth.iter().map(|t| Window::around(t.x + 0.7, t.y - 0.6, 9).unwrap()).collect();
    windows.push(Window { x0: -4, y0: 60, width: 9, height: 9 });
    windows.push(Window { x0: 500, y0: 60, width: 9, height: 9 });
    // Poisoned copy: everything outside the windows is NaN or +inf or huge.
    let mut poisoned = vec![f32::NAN; w * h];
    for (k, p) in poisoned.iter_mut().enumerate() {
        *p = match k % 3 {
            0 => f32::NAN,
            1 => f32::INFINITY,
            _ => 1e9,
        };
    }
    for win in &windows {
        for j in win.y0.max(0)..(win.y0 + win.height as i64).min(h as i64) {
            for i in win.x0.max(0)..(win.x0 + win.width as i64).min(w as i64) {
                let k = j as usize * w + i as usize;
                poisoned[k] = clean[k];
            }
        }
    }
    for method in [Method::Roi, Method::Iwc, Method::Fit] {
        let mut det = Detector::new(cfg(method)).unwrap();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        det.measure_windows(&Frame::contiguous(&clean, w, h).unwrap(), &windows, &mut a);
        det.measure_windows(&Frame::contiguous(&poisoned, w, h).unwrap(), &windows, &mut b);
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "{method:?}");
        for (t, r) in truth.iter().zip(&a) {
            assert_eq!(r.status, WindowStatus::Measured);
            let s = r.star.unwrap();
            assert!((s.x_px - t.x).abs() < 0.15 && (s.y_px - t.y).abs() < 0.15, "{method:?} {s:?} vs {t:?}");
        }
        assert_eq!(a[truth.len()].status, WindowStatus::NotFound);
        assert_eq!(a[truth.len() + 1].status, WindowStatus::OutsideFrame);
    }
}

#[test]
fn window_at_the_frame_edge_is_clipped_and_flagged() {
    let (w, h) = (40, 40);
    let t = TrueStar { x: 1.6, y: 20.4, flux: 2e4, sigma: 0.9 };
    let img = noisy_u16(&render(w, h, 100.0, &[t]), 2.0, 14);
    let mut det = Detector::new(cfg(Method::Fit)).unwrap();
    let mut out = Vec::new();
    det.measure_windows(&Frame::contiguous(&img, w, h).unwrap(), &[Window::around(1.6, 20.4, 9).unwrap()], &mut out);
    let s = out[0].star.expect("measured");
    assert!(s.flags & FLAG_EDGE != 0);
    assert!((s.x_px - t.x).abs() < 0.1 && (s.y_px - t.y).abs() < 0.1, "{s:?}");
    let d = det.detect(&Frame::contiguous(&img, w, h).unwrap());
    assert_eq!(d.stars.len(), 1);
    assert!(d.stars[0].flags & FLAG_EDGE != 0);
}

#[test]
fn bad_frames_give_outcomes_not_panics() {
    let mut det = Detector::new(DetectConfig::default()).unwrap();
    assert!(Frame::<u16>::contiguous(&[], 0, 0).is_err());
    assert!(Frame::<u16>::contiguous(&[1, 2, 3], 2, 2).is_err());
    let one = [7u16];
    assert_eq!(det.detect(&Frame::contiguous(&one, 1, 1).unwrap()).status, FrameStatus::TooSmall);
    let zeros = vec![0u16; 64 * 64];
    let d = det.detect(&Frame::contiguous(&zeros, 64, 64).unwrap());
    assert_eq!(d.status, FrameStatus::Blank);
    assert!(d.stars.is_empty());
    let zf = vec![0.0f32; 64 * 64];
    assert_eq!(det.detect(&Frame::contiguous(&zf, 64, 64).unwrap()).status, FrameStatus::Blank);
    let sat = vec![65535u16; 64 * 64];
    assert_eq!(det.detect(&Frame::contiguous(&sat, 64, 64).unwrap()).status, FrameStatus::Saturated);
    let sat8 = vec![255u8; 30 * 20];
    assert_eq!(det.detect(&Frame::contiguous(&sat8, 30, 20).unwrap()).status, FrameStatus::Saturated);
    let nan = vec![f32::NAN; 64 * 64];
    assert_eq!(det.detect(&Frame::contiguous(&nan, 64, 64).unwrap()).status, FrameStatus::NonFinite);
    let inf = vec![f64::INFINITY; 64 * 64];
    let d = det.detect(&Frame::contiguous(&inf, 64, 64).unwrap());
    assert!(!d.status.is_usable());
    let ninf = vec![f64::NEG_INFINITY; 16 * 16];
    assert_eq!(det.detect(&Frame::contiguous(&ninf, 16, 16).unwrap()).status, FrameStatus::NonFinite);
    // Thin frames: 2 rows, 3 rows.
    let thin = vec![5u8; 100 * 2];
    assert_eq!(det.detect(&Frame::contiguous(&thin, 100, 2).unwrap()).status, FrameStatus::TooSmall);
    let mut thin3 = vec![5u8; 100 * 3];
    thin3[150] = 200;
    thin3[151] = 150;
    thin3[149] = 150;
    let d = det.detect(&Frame::contiguous(&thin3, 100, 3).unwrap());
    assert!(d.status.is_usable());
}

#[test]
fn nonfinite_pixels_in_a_star_are_skipped_and_flagged() {
    let (w, h) = (64, 64);
    let t = TrueStar { x: 30.4, y: 31.7, flux: 3e4, sigma: 1.0 };
    let mut img: Vec<f32> = noisy_u16(&render(w, h, 100.0, &[t]), 3.0, 15).iter().map(|&v| f32::from(v)).collect();
    img[33 * w + 33] = f32::NAN;
    img[5 * w + 5] = f32::NAN;
    img[50 * w + 10] = f32::NEG_INFINITY;
    for method in [Method::Roi, Method::Iwc, Method::Fit] {
        let d = Detector::new(cfg(method)).unwrap().detect(&Frame::contiguous(&img, w, h).unwrap());
        assert_eq!(d.stars.len(), 1, "{method:?} {d:?}");
        let s = d.stars[0];
        assert!(s.flags & FLAG_BAD_PIXELS != 0);
        assert!((s.x_px - t.x).abs() < 0.1 && (s.y_px - t.y).abs() < 0.1, "{method:?} {s:?}");
    }
}

#[test]
fn too_many_crossings_is_an_outcome_in_one_pass() {
    // 1024 x 1024 with an isolated spike every third pixel in both axes: 116 k crossings.
    let (w, h) = (1024, 1024);
    let mut img = vec![100u16; w * h];
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    for v in img.iter_mut() {
        *v += rng.random_range(0..6u16);
    }
    for j in (0..h).step_by(3) {
        for i in (0..w).step_by(3) {
            img[j * w + i] = 5000;
        }
    }
    let d = Detector::new(DetectConfig::default()).unwrap().detect(&Frame::contiguous(&img, w, h).unwrap());
    assert_eq!(d.status, FrameStatus::TooManyCrossings);
    assert!(d.stars.is_empty());
    // Daylight: a bright frame with a strong structure (half the frame far above the other half's median).
    let mut day = vec![1000u16; w * h];
    for (k, v) in day.iter_mut().enumerate() {
        if (k / w) % 64 < 24 {
            *v = 30000 + (k % 7) as u16;
        } else {
            *v += (k % 5) as u16;
        }
    }
    let d = Detector::new(DetectConfig::default()).unwrap().detect(&Frame::contiguous(&day, w, h).unwrap());
    assert_eq!(d.status, FrameStatus::TooManyCrossings, "{:?}", d.status);
}

#[test]
fn invalid_settings_are_errors_naming_the_field() {
    let bad = [
        DetectConfig { k_sigma: 0.0, ..Default::default() },
        DetectConfig { k_sigma: f64::NAN, ..Default::default() },
        DetectConfig { roi_px: 8, ..Default::default() },
        DetectConfig { roi_px: 65, ..Default::default() },
        DetectConfig { max_stars: 0, ..Default::default() },
        DetectConfig { sigma_dn: Some(-1.0), ..Default::default() },
        DetectConfig { local_background_cell_px: Some(2), ..Default::default() },
        DetectConfig { max_crossing_fraction: 0.0, ..Default::default() },
    ];
    let fields = [
        "k_sigma",
        "k_sigma",
        "roi_px",
        "roi_px",
        "max_stars",
        "sigma_dn",
        "local_background_cell_px",
        "max_crossing_fraction",
    ];
    for (c, f) in bad.iter().zip(fields) {
        let e = Detector::new(*c).unwrap_err().to_string();
        assert!(e.contains(f), "{e}");
    }
}

#[test]
fn local_background_handles_a_gradient() {
    let (w, h) = (256, 256);
    let truth = random_stars(15, w, h, 1.0, (5e3, 5e4), 10.0, 16.0, 17);
    let mut model = render(w, h, 100.0, &truth);
    // Moon glow: +0 .. +3000 DN across the frame, plus a bright corner.
    for j in 0..h {
        for i in 0..w {
            let r2 = ((i as f64 - 300.0).powi(2) + (j as f64 + 40.0).powi(2)) / 1e4;
            model[j * w + i] += 3000.0 * (-r2 / 4.0).exp() + 5.0 * i as f64;
        }
    }
    let img = noisy_u16(&model, 3.0, 18);
    let frame = Frame::contiguous(&img, w, h).unwrap();
    let d =
        Detector::new(DetectConfig { local_background_cell_px: Some(32), ..cfg(Method::Iwc) }).unwrap().detect(&frame);
    assert!(d.local_background);
    let matched = truth
        .iter()
        .filter(|t| d.stars.iter().filter(|s| (s.x_px - t.x).hypot(s.y_px - t.y) < 1.0).count() == 1)
        .count();
    assert!(matched >= 14, "matched {matched} of 15; {} stars", d.stars.len());
    assert!(d.stars.len() <= 16, "{} stars", d.stars.len());
    // The global threshold cannot cope: the glow crosses it (too many crossings or junk instead of stars).
    let g = Detector::new(cfg(Method::Iwc)).unwrap().detect(&frame);
    let junk = g.stars.iter().filter(|s| truth.iter().all(|t| (s.x_px - t.x).hypot(s.y_px - t.y) > 2.0)).count();
    assert!(g.status == FrameStatus::TooManyCrossings || junk > 0 || g.stars.len() < 14);
}

#[test]
fn eight_bit_frame_with_sky_clipped_at_zero() {
    let (w, h) = (200, 200);
    let truth = random_stars(10, w, h, 1.3, (500.0, 5000.0), 10.0, 16.0, 19);
    let m = render(w, h, 1.0, &truth);
    let mut rng = ChaCha8Rng::seed_from_u64(20);
    let n = Normal::new(0.0, 1.5).unwrap();
    let img: Vec<u8> = m.iter().map(|&v| (v + n.sample(&mut rng)).round().clamp(0.0, 255.0) as u8).collect();
    let d = Detector::new(cfg(Method::Iwc)).unwrap().detect(&Frame::contiguous(&img, w, h).unwrap());
    assert!(d.sigma_dn > 0.7 && d.sigma_dn < 3.0, "sigma {}", d.sigma_dn);
    let real = d.stars.iter().filter(|s| truth.iter().any(|t| (s.x_px - t.x).hypot(s.y_px - t.y) < 1.0)).count();
    assert!(real >= 9, "{real} real of {}", d.stars.len());
    assert!(d.stars.len() - real <= 1);
}

#[test]
fn reused_detector_gives_identical_results() {
    let (w, h) = (128, 96);
    let truth = random_stars(8, w, h, 1.0, (3e3, 3e4), 8.0, 12.0, 21);
    let img = noisy_u16(&render(w, h, 100.0, &truth), 3.0, 22);
    let other = noisy_u16(&render(w, h, 300.0, &truth[..3]), 8.0, 23);
    let mut det = Detector::new(cfg(Method::Fit)).unwrap();
    let first = det.detect(&Frame::contiguous(&img, w, h).unwrap());
    let mut out = first.clone();
    det.detect_into(&Frame::contiguous(&other, w, h).unwrap(), &mut out);
    det.detect_into(&Frame::contiguous(&img, w, h).unwrap(), &mut out);
    assert_eq!(format!("{first:?}"), format!("{out:?}"));
}

#[test]
fn uncertainty_matches_scatter_and_fit_is_near_the_bound() {
    use startrack::detect::centroid::crlb::{BoundParams, position_bound_mean_px};
    // sigma 1 px, 1e4 e-, read noise 5 e-, gain 1; 300 trials at random phases.
    let (w, h) = (21, 21);
    let mut rng = ChaCha8Rng::seed_from_u64(24);
    let (flux, rn) = (1e4, 5.0);
    let mut det = Detector::new(DetectConfig {
        gain_e_per_dn: Some(1.0),
        sigma_dn: Some(rn),
        background_dn: Some(0.0),
        centroid: CentroidOptions { method: Method::Fit, psf_sigma_px: None, fit_background: false },
        ..Default::default()
    })
    .unwrap();
    let (mut se, mut sv, mut n) = (0.0, 0.0, 0);
    for k in 0..300 {
        let t =
            TrueStar { x: 10.0 + rng.random_range(0.0..1.0), y: 10.0 + rng.random_range(0.0..1.0), flux, sigma: 1.0 };
        let m = render(w, h, 0.0, &[t]);
        let mut r2 = ChaCha8Rng::seed_from_u64(1000 + k);
        let nrm = Normal::new(0.0, rn).unwrap();
        let img: Vec<f64> =
            m.iter().map(|&v| Poisson::new(v.max(1e-12)).unwrap().sample(&mut r2) + nrm.sample(&mut r2)).collect();
        let mut out = Vec::new();
        det.measure_windows(
            &Frame::contiguous(&img, w, h).unwrap(),
            &[Window { x0: 0, y0: 0, width: w, height: h }],
            &mut out,
        );
        let s = out[0].star.unwrap();
        se += (s.x_px - t.x).powi(2) + (s.y_px - t.y).powi(2);
        sv += s.sigma_x_px.powi(2) + s.sigma_y_px.powi(2);
        n += 2;
    }
    let rms = (se / n as f64).sqrt();
    let pred = (sv / n as f64).sqrt();
    let p = BoundParams {
        psf_sigma_px: 1.0,
        flux_e: flux,
        background_e: 0.0,
        read_noise_e: rn,
        stamp_px: 9,
        background_unknown: false,
    };
    let bound = position_bound_mean_px(&p, 8).unwrap();
    eprintln!("fit rms {rms:.5} px, predicted {pred:.5}, CRLB {bound:.5}");
    assert!(rms < 1.2 * bound, "rms {rms} bound {bound}");
    assert!((pred / rms - 1.0).abs() < 0.15, "pred {pred} rms {rms}");
}

#[test]
fn pure_noise_gives_no_stars() {
    // 1 Mpx of Poisson(100) + read noise: at 5 sigma a few single pixels cross; the SNR test removes them
    // (the ROI estimator's flux is noisier, so now and then one survives: at most one per frame here).
    let (w, h) = (1024, 1024);
    for seed in [25, 26, 27] {
        let img = noisy_u16(&vec![100.0; w * h], 3.0, seed);
        for method in [Method::Roi, Method::Iwc, Method::Fit] {
            let d = Detector::new(cfg(method)).unwrap().detect(&Frame::contiguous(&img, w, h).unwrap());
            let allowed = if method == Method::Roi { 1 } else { 0 };
            assert!(d.stars.len() <= allowed, "{method:?} seed {seed}: {:?}", d.stars);
        }
    }
}

#[test]
fn fitted_width_is_unbiased_where_the_moment_width_is_not() {
    use startrack::detect::centroid::{NoiseModel, Stamp, check, moment_sigma};
    // A 1 px PSF at SNR ~20 on a 9 x 9 stamp, 400 noise draws: the second-moment width is widened by the wing
    // noise, the least-squares width at the true position is not.
    let (w, h, s_true) = (9usize, 9usize, 1.0);
    let star = TrueStar { x: 4.3, y: 4.6, flux: 600.0, sigma: s_true };
    let clean = render(w, h, 100.0, &[star]);
    let noise = NoiseModel { background_dn: 100.0, sigma_dn: 5.0, gain_e_per_dn: Some(1.0) };
    let (mut fit, mut mom, mut n) = (0.0, 0.0, 0);
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let g = Normal::new(0.0, 1.0).unwrap();
    for _ in 0..400 {
        let v: Vec<f64> = clean.iter().map(|&m| m + g.sample(&mut rng) * noise.variance(m - 100.0).sqrt()).collect();
        let st = Stamp { values: &v, w, h, x0: 0.0, y0: 0.0 };
        let m0 = moment_sigma(&st, 100.0, star.x, star.y);
        if let Some(s) = check::fit_width(&st, &noise, star.x, star.y, m0) {
            fit += s;
            mom += m0;
            n += 1;
        }
    }
    let (fit, mom) = (fit / n as f64, mom / n as f64);
    assert!(n > 390, "fit failed {} times", 400 - n);
    assert!((fit - s_true).abs() < 0.03, "fitted width {fit}");
    assert!(mom - s_true > 0.1, "moment width {mom} (the test needs the bias it removes)");
}
