//! The simulator's checks (issue 3): flux conservation, dark-frame statistics, saturation, determinism,
//! centroid truth, smear length, windows and bad input.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use nalgebra::Vector3;
use proptest::prelude::*;
use startrack::camera::{Camera, CameraParams};
use startrack_sim::{
    GaussianPsf, RenderOptions, Sensor, SensorParams, SimError, Simulator, Star, Window, smear_path_px,
};

fn sim(params: SensorParams, w: u32, h: u32, sigma_px: f64) -> Simulator {
    let sensor = Sensor::new(params, w, h, 11).expect("valid sensor");
    Simulator::new(sensor, Box::new(GaussianPsf::new(sigma_px).expect("valid psf"))).expect("simulator")
}

fn noise_free() -> RenderOptions {
    RenderOptions { shot_noise: false, keep_electrons: true, ..RenderOptions::default() }
}

fn electrons(frame: &startrack_sim::Frame) -> &[f32] {
    frame.electrons.as_deref().expect("electron image kept")
}

/// Flux-weighted centre and second moments `(cx, cy, sxx, syy, sxy)` of an image, pixel centres at +0.5.
fn moments(img: &[f32], w: usize) -> (f64, f64, f64, f64, f64) {
    let (mut s, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for (i, &v) in img.iter().enumerate() {
        let (x, y) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
        s += f64::from(v);
        sx += f64::from(v) * x;
        sy += f64::from(v) * y;
    }
    let (cx, cy) = (sx / s, sy / s);
    let (mut xx, mut yy, mut xy) = (0.0, 0.0, 0.0);
    for (i, &v) in img.iter().enumerate() {
        let (dx, dy) = ((i % w) as f64 + 0.5 - cx, (i / w) as f64 + 0.5 - cy);
        xx += f64::from(v) * dx * dx;
        yy += f64::from(v) * dy * dy;
        xy += f64::from(v) * dx * dy;
    }
    (cx, cy, xx / s, yy / s, xy / s)
}

#[test]
fn isolated_noise_free_star_conserves_electrons() {
    let e = 12_345.0;
    let mut s = sim(SensorParams::ideal(), 64, 64, 1.3);
    let f = s.render(&[Star::new(7, 31.37, 30.82, e)], &noise_free(), 1).expect("frame");
    let total: f64 = electrons(&f).iter().map(|&v| f64::from(v)).sum();
    assert!((total / e - 1.0).abs() < 0.01, "default 5-sigma stamp: {total}");
    assert!((f.truth.stars[0].electrons_in_frame - total).abs() < 1e-3 * e * 1e-3);

    // A wide stamp (12 sigma) keeps every electron (to f32 rounding of the pixels).
    let sensor = Sensor::new(SensorParams::ideal(), 64, 64, 11).expect("sensor");
    let psf = GaussianPsf::new(1.3).and_then(|p| p.with_support_sigmas(12.0)).expect("psf");
    let mut s = Simulator::new(sensor, Box::new(psf)).expect("sim");
    let f = s.render(&[Star::new(7, 31.37, 30.82, e)], &noise_free(), 1).expect("frame");
    let total: f64 = electrons(&f).iter().map(|&v| f64::from(v)).sum();
    assert!((total - e).abs() < 1e-6 * e, "wide stamp: {total}");
    assert_eq!(f.truth.stars[0].id, 7);
}

#[test]
fn noisy_star_mean_matches_input() {
    // With photon noise the expected sum is still the input: average 200 frames of a background-free sensor.
    let e = 5_000.0;
    let mut s = sim(SensorParams::ideal(), 32, 32, 1.0);
    let opts = RenderOptions { keep_electrons: true, ..RenderOptions::default() };
    let mut acc = 0.0;
    for seed in 0..200 {
        let f = s.render(&[Star::new(0, 16.2, 15.7, e)], &opts, seed).expect("frame");
        acc += electrons(&f).iter().map(|&v| f64::from(v)).sum::<f64>();
    }
    let mean = acc / 200.0;
    // Standard error sqrt(e / 200) = 5 e-.
    assert!((mean - e).abs() < 25.0, "mean {mean}");
}

fn dark_stats(params: SensorParams) -> (f64, f64) {
    let mut s = sim(params, 1024, 1024, 1.0);
    let f = s.render(&[], &RenderOptions::default(), 3).expect("frame");
    let n = f.dn.len() as f64;
    let mean = f.dn.iter().map(|&d| f64::from(d)).sum::<f64>() / n;
    let var = f.dn.iter().map(|&d| (f64::from(d) - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

#[test]
fn dark_frame_mean_and_spread_match_bias_dark_and_read_noise() {
    for &(gain, dark, read, t) in &[(1.0, 50.0, 5.0, 1.0), (2.0, 400.0, 12.0, 0.25), (0.5, 3.0, 2.0, 2.0)] {
        let p = SensorParams {
            gain_e_per_dn: gain,
            bias_dn: 100.0,
            read_noise_e: read,
            dark_current_e_per_s: dark,
            exposure_s: t,
            ..SensorParams::ideal()
        };
        let (mean, std) = dark_stats(p);
        let expect_mean = 100.0 + dark * t / gain;
        // Shot noise of the dark charge + read noise, in DN, + the rounding's 1/12 DN^2.
        let expect_std = ((dark * t + read * read) / (gain * gain) + 1.0 / 12.0).sqrt();
        assert!((mean / expect_mean - 1.0).abs() < 0.02, "gain {gain}: mean {mean} vs {expect_mean}");
        assert!((std / expect_std - 1.0).abs() < 0.02, "gain {gain}: std {std} vs {expect_std}");
    }
}

#[test]
fn dark_frame_with_dsnu_has_the_extra_spread() {
    let p = SensorParams {
        bias_dn: 100.0,
        read_noise_e: 4.0,
        dark_current_e_per_s: 20.0,
        dsnu_e_per_s: 3.0,
        ..SensorParams::ideal()
    };
    let (mean, std) = dark_stats(p);
    let expect_std = (20.0 + 9.0 + 16.0 + 1.0 / 12.0f64).sqrt();
    assert!((mean / 120.0 - 1.0).abs() < 0.02, "mean {mean}");
    assert!((std / expect_std - 1.0).abs() < 0.02, "std {std} vs {expect_std}");
}

#[test]
fn saturation_clips_at_full_well_and_at_adc_max() {
    // Full well below the ADC range: the peak reads bias + full_well / gain.
    let p = SensorParams {
        full_well_e: 10_000.0,
        bias_dn: 50.0,
        gain_e_per_dn: 4.0,
        adc_bits: 14,
        ..SensorParams::ideal()
    };
    let mut s = sim(p, 32, 32, 1.0);
    let opts = RenderOptions { shot_noise: false, ..RenderOptions::default() };
    let f = s.render(&[Star::new(0, 16.5, 16.5, 1e7)], &opts, 1).expect("frame");
    let peak = *f.dn.iter().max().expect("pixels");
    assert_eq!(peak, 50 + 2500);
    let f = s.render(&[Star::new(0, 16.5, 16.5, 1e7)], &RenderOptions::default(), 1).expect("frame");
    assert_eq!(*f.dn.iter().max().expect("pixels"), 50 + 2500, "with shot noise too");

    // ADC range below the full well: the peak reads 2^bits - 1.
    let p = SensorParams {
        full_well_e: 60_000.0,
        bias_dn: 50.0,
        gain_e_per_dn: 1.0,
        adc_bits: 12,
        read_noise_e: 3.0,
        ..SensorParams::ideal()
    };
    let mut s = sim(p, 32, 32, 1.0);
    let f = s.render(&[Star::new(0, 16.5, 16.5, 1e7)], &RenderOptions::default(), 1).expect("frame");
    assert_eq!(*f.dn.iter().max().expect("pixels"), 4095);
    assert!(f.dn.iter().filter(|&&d| d == 4095).count() > 4);
}

#[test]
fn same_seed_same_bytes_different_seed_different_bytes_shared_fixed_pattern() {
    let p = SensorParams { cosmic_hits_per_frame: 5.0, ..SensorParams::default() };
    let stars: Vec<Star> =
        (0..20).map(|k| Star::new(k, 10.0 + 9.7 * k as f64, 20.0 + 8.1 * k as f64, 3000.0)).collect();
    let mut a = sim(p, 256, 256, 1.2);
    let mut b = sim(p, 256, 256, 1.2);
    let opts = RenderOptions::default();
    let fa = a.render(&stars, &opts, 99).expect("frame");
    let fb = b.render(&stars, &opts, 99).expect("frame");
    assert_eq!(fa.dn, fb.dn);
    assert_eq!(fa.truth, fb.truth);
    let fc = a.render(&stars, &opts, 100).expect("frame");
    assert_ne!(fa.dn, fc.dn);
    // Same sensor: the hot pixels are the same in both frames; the hits are not.
    assert!(!fa.truth.hot_pixels.is_empty());
    assert_eq!(fa.truth.hot_pixels, fc.truth.hot_pixels);
    assert_ne!(fa.truth.hits, fc.truth.hits);
    // With the electron image kept (a different, slower path: another realisation), the DN image is the
    // digitised electron image, and it is deterministic too.
    let keep = RenderOptions { keep_electrons: true, ..opts.clone() };
    let fk = a.render(&stars, &keep, 99).expect("frame");
    assert_eq!(fk.dn, b.render(&stars, &keep, 99).expect("frame").dn);
    let dn_max = f64::from((1u32 << p.adc_bits) - 1);
    let mismatched = electrons(&fk)
        .iter()
        .zip(&fk.dn)
        .filter(|&(&e, &d)| {
            let expect = (p.bias_dn + f64::from(e) / p.gain_e_per_dn + 0.5).floor().clamp(0.0, dn_max);
            (expect - f64::from(d)).abs() > 0.0
        })
        .count();
    assert!(mismatched <= 3, "{mismatched} pixels where DN != ADC(electrons)");
    // A different fixed-pattern seed gives a different sensor.
    let other = Sensor::new(p, 256, 256, 12).expect("sensor");
    assert_ne!(other.hot_pixels(), a.sensor().hot_pixels());
}

#[test]
fn adding_a_star_does_not_change_the_others() {
    let mut s = sim(SensorParams::default(), 128, 128, 1.0);
    let one = [Star::new(0, 30.3, 40.6, 4000.0)];
    let two = [one[0], Star::new(1, 100.0, 100.0, 4000.0)];
    let fa = s.render(&one, &RenderOptions::default(), 5).expect("frame");
    let fb = s.render(&two, &RenderOptions::default(), 5).expect("frame");
    for row in 30..50 {
        for col in 20..40 {
            assert_eq!(fa.dn_at(col, row), fb.dn_at(col, row));
        }
    }
}

fn centre_error(x: f64, y: f64, sigma: f64) -> f64 {
    let mut s = sim(SensorParams::ideal(), 48, 48, sigma);
    let f = s.render(&[Star::new(0, x, y, 1e5)], &noise_free(), 0).expect("frame");
    let (cx, cy, ..) = moments(electrons(&f), 48);
    let t = f.truth.stars[0];
    assert_eq!((t.x_px, t.y_px), (x, y));
    (cx - x).abs().max((cy - y).abs())
}

#[test]
fn noise_free_centroid_matches_truth_at_sub_pixel_phases() {
    for &sigma in &[0.6, 1.0, 1.8] {
        for &(fx, fy) in &[(0.0, 0.0), (0.5, 0.5), (0.25, 0.75), (0.1, 0.93), (0.61, 0.33)] {
            let err = centre_error(24.0 + fx, 23.0 + fy, sigma);
            assert!(err < 0.01, "sigma {sigma}, phase ({fx}, {fy}): {err} px");
        }
    }
}

#[test]
fn smeared_star_length_matches_rate_times_exposure() {
    let focal_px = 1500.0;
    let cam = Camera::new(CameraParams::pinhole(256, 256, focal_px)).expect("camera");
    let omega = Vector3::new(0.004, 0.003, 0.0); // rad/s, cross-boresight
    let exposure_s = 2.0;
    let (start, end) = smear_path_px(&cam, [128.0, 128.0], &omega, exposure_s).expect("path");
    let length = ((end[0] - start[0]).powi(2) + (end[1] - start[1]).powi(2)).sqrt();
    let expect = focal_px * 2.0 * (omega.norm() * exposure_s / 2.0).tan();
    assert!((length - expect).abs() < 1e-6, "{length} vs {expect}");
    assert!((length - focal_px * omega.norm() * exposure_s).abs() < 1e-3 * length, "small-angle rate x exposure");

    let sigma = 1.0;
    let mut s = sim(SensorParams::ideal(), 256, 256, sigma);
    let moving = Star::new(0, start[0], start[1], 1e6).moving_to(end);
    let f = s.render(&[moving], &noise_free(), 0).expect("frame");
    let (cx, cy, xx, yy, xy) = moments(electrons(&f), 256);
    // Along the path the variance is sigma^2 + 1/12 (pixels) + L^2/12; across it sigma^2 + 1/12.
    let tr = xx + yy;
    let det = xx * yy - xy * xy;
    let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
    let (along, across) = (tr / 2.0 + disc, tr / 2.0 - disc);
    let measured = (12.0 * (along - across)).sqrt();
    assert!((measured / length - 1.0).abs() < 0.01, "measured {measured} vs {length}");
    assert!((cx - 128.0).abs() < 0.01 && (cy - 128.0).abs() < 0.01, "centre ({cx}, {cy})");
    let t = f.truth.stars[0];
    assert!((t.x_px - 128.0).abs() < 1e-9 && (t.y_px - 128.0).abs() < 1e-9);
}

#[test]
fn windows_digitise_only_inside() {
    let mut s = sim(SensorParams::default(), 128, 96, 1.0);
    let opts = RenderOptions {
        windows: vec![Window::new(10, 10, 20, 16), Window::new(100, 80, 28, 16)],
        ..RenderOptions::default()
    };
    let f = s.render(&[Star::new(0, 20.0, 18.0, 5000.0)], &opts, 1).expect("frame");
    for row in 0..96 {
        for col in 0..128 {
            let inside = (10..30).contains(&col) && (10..26).contains(&row)
                || (100..128).contains(&col) && (80..96).contains(&row);
            assert_eq!(f.dn_at(col, row) > 0, inside, "({col}, {row})");
        }
    }
    let bad = RenderOptions {
        windows: vec![Window::new(0, 0, 8, 8), Window::new(120, 90, 16, 8)],
        ..RenderOptions::default()
    };
    let err = s.render(&[], &bad, 1).expect_err("outside");
    assert!(matches!(err, SimError::WindowOutsideFrame { index: 1, .. }));
    assert!(err.to_string().contains("windows[1]"), "{err}");
}

#[test]
fn hits_and_hot_pixels_are_in_the_truth_and_the_image() {
    let p = SensorParams {
        hot_pixel_fraction: 1e-3,
        hot_pixel_dark_e_per_s: 500.0,
        cosmic_hits_per_frame: 30.0,
        cosmic_mean_e: 3000.0,
        cosmic_max_track_px: 5.0,
        ..SensorParams::ideal()
    };
    let mut s = sim(p, 200, 150, 1.0);
    let f = s.render(&[], &noise_free(), 8).expect("frame");
    let img = electrons(&f);
    assert_eq!(f.truth.hot_pixels.len(), 30);
    assert!(!f.truth.hits.is_empty());
    let hit_total: f64 = f.truth.hits.iter().map(|h| h.electrons).sum();
    let hot_total: f64 = f.truth.hot_pixels.iter().map(|h| h.electrons).sum();
    let image_total: f64 = img.iter().map(|&v| f64::from(v)).sum();
    assert!(
        (image_total - hit_total - hot_total).abs() < 1e-3 * image_total,
        "{image_total} vs {hit_total} + {hot_total}"
    );
    for hp in &f.truth.hot_pixels {
        let v = f64::from(img[hp.y_px as usize * 200 + hp.x_px as usize]);
        assert!(v >= hp.electrons - 1e-2 * hp.electrons.max(1.0), "hot pixel {hp:?}: {v}");
    }
    for h in &f.truth.hits {
        assert!(h.length_px <= 5.0 && h.n_pixels >= 1);
        assert!(h.x_px >= 0.0 && h.x_px <= 200.0 && h.y_px >= 0.0 && h.y_px <= 150.0);
    }
}

#[test]
fn bad_sensor_params_name_the_field() {
    let cases: [(SensorParams, &str); 8] = [
        (SensorParams { exposure_s: 0.0, ..SensorParams::default() }, "exposure_s"),
        (SensorParams { exposure_s: -1.0, ..SensorParams::default() }, "exposure_s"),
        (SensorParams { gain_e_per_dn: 0.0, ..SensorParams::default() }, "gain_e_per_dn"),
        (SensorParams { read_noise_e: f64::NAN, ..SensorParams::default() }, "read_noise_e"),
        (SensorParams { adc_bits: 17, ..SensorParams::default() }, "adc_bits"),
        (SensorParams { prnu_rms: 1.5, ..SensorParams::default() }, "prnu_rms"),
        (SensorParams { pixel_pitch_um: -5.5, ..SensorParams::default() }, "pixel_pitch_um"),
        (SensorParams { hot_pixel_fraction: 2.0, ..SensorParams::default() }, "hot_pixel_fraction"),
    ];
    for (p, field) in cases {
        let err = Sensor::new(p, 64, 64, 0).expect_err(field);
        let msg = err.to_string();
        assert!(msg.contains(field) && msg.contains("must be"), "{msg}");
    }
    assert!(Sensor::new(SensorParams::default(), 0, 64, 0).expect_err("width").to_string().contains("width_px"));
    let mut s = sim(SensorParams::ideal(), 16, 16, 1.0);
    let err = s.render(&[Star::new(0, 1.0, 1.0, -5.0)], &RenderOptions::default(), 0).expect_err("negative");
    assert!(err.to_string().contains("stars[0].electrons"));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Anywhere the star's light is on the frame: at least 6 sigma (12 px) from every edge, so that what falls
    /// off the 48 px frame (about 2 (1 - Phi(d / sigma)) per axis) stays far below the 1e-5 tolerance; a star
    /// 8 px from an edge with sigma 1.88 px loses 2e-5 of its flux, which is physics, not an error.
    #[test]
    fn centroid_and_flux_hold_anywhere(x in 12.0f64..36.0, y in 12.0f64..36.0, sigma in 0.6f64..2.0) {
        let e = 1e4;
        let mut s = sim(SensorParams::ideal(), 48, 48, sigma);
        let f = s.render(&[Star::new(0, x, y, e)], &noise_free(), 0).expect("frame");
        let img = electrons(&f);
        let total: f64 = img.iter().map(|&v| f64::from(v)).sum();
        prop_assert!((total / e - 1.0).abs() < 1e-5);
        let (cx, cy, ..) = moments(img, 48);
        prop_assert!((cx - x).abs() < 0.01 && (cy - y).abs() < 0.01);
    }

    #[test]
    fn any_non_positive_exposure_is_rejected(t in -1e3f64..=0.0) {
        let p = SensorParams { exposure_s: t, ..SensorParams::default() };
        let err = p.validate().expect_err("non-positive exposure");
        prop_assert!(err.to_string().contains("exposure_s"));
    }
}
