//! Allocation counts of the per-frame hot paths, measured with the counting global allocator.
//!
//! Frames are rendered with `startrack-sim` (default sensor: read noise, dark current, PRNU, hot pixels, cosmic
//! rays) BEFORE counting. Each path gets one warm-up call (its buffers grow to the frame's needs), then further
//! calls on *different* frames (same scene, other noise seeds) are counted and must allocate nothing.
//!
//! Every test does its work on its own thread (libtest's test thread), and the counter is per thread, so tests
//! running in parallel do not disturb each other's counts.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};
use startrack::attitude::pointing::{Pointing, cam_from_icrs_from_pointing};
use startrack::camera::{Camera, CameraParams, focal_length_px_from_fov};
use startrack::catalog::Catalog;
use startrack::detect::centroid::{CentroidOptions, Method};
use startrack::detect::image::{AnyFrame, Frame};
use startrack::detect::{DetectConfig, Detections, Detector, FrameStatus, Window, WindowResult, WindowStatus};
use startrack::field::stars_in_field;
use startrack::track::{PriorAcquirer, PriorAcquirerConfig, TrackState, Tracker, TrackerConfig};
use startrack::units::{ARCSEC, DEG};
use startrack_alloccheck::{CountingAlloc, allocations_during};
use startrack_sim::{GaussianPsf, RenderOptions, Sensor, SensorParams, Simulator, Star};

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

const W: usize = 1024;
/// Frames counted after the warm-up, per path.
const N_COUNTED: usize = 8;

/// SplitMix64: deterministic positions and fluxes without a dependency.
fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// 50 stars at pseudo-random positions (16 px from the edges), 3 000 - 30 000 e-.
fn field_stars() -> Vec<Star> {
    let mut s = 7u64;
    (0..50)
        .map(|k| {
            let x = 16.0 + splitmix(&mut s) * (W as f64 - 32.0);
            let y = 16.0 + splitmix(&mut s) * (W as f64 - 32.0);
            let e = 3000.0 * 10f64.powf(splitmix(&mut s));
            Star::new(k, x, y, e)
        })
        .collect()
}

/// `1 + N_COUNTED` frames of the same 50-star scene with different noise seeds (default sensor, PSF 1.2 px).
fn detection_frames(stars: &[Star]) -> Vec<Vec<u16>> {
    let sensor = Sensor::new(SensorParams::default(), W as u32, W as u32, 3).unwrap();
    let mut sim = Simulator::new(sensor, Box::new(GaussianPsf::new(1.2).unwrap())).unwrap();
    (0..=N_COUNTED).map(|k| sim.render(stars, &RenderOptions::default(), 100 + k as u64).unwrap().dn).collect()
}

fn detect_config(method: Method, local_cell: Option<usize>) -> DetectConfig {
    DetectConfig {
        centroid: CentroidOptions { method, ..Default::default() },
        local_background_cell_px: local_cell,
        gain_e_per_dn: Some(1.0),
        ..Default::default()
    }
}

/// Warm-up `detect_into` on frame 0, then the allocation count of each further frame.
fn detect_counts(cfg: DetectConfig, frames: &[Vec<u16>]) -> Vec<u64> {
    let mut det = Detector::new(cfg).unwrap();
    let mut out = Detections::default();
    let f0 = Frame::contiguous(&frames[0], W, W).unwrap();
    det.detect_into(&f0, &mut out);
    assert_eq!(out.status, FrameStatus::Ok);
    assert!(out.stars.len() >= 45, "warm-up found {} stars", out.stars.len());
    frames[1..]
        .iter()
        .map(|img| {
            let f = Frame::contiguous(img, W, W).unwrap();
            let ((), n) = allocations_during(|| det.detect_into(&f, &mut out));
            assert_eq!(out.status, FrameStatus::Ok);
            assert!(out.stars.len() >= 45, "found {} stars", out.stars.len());
            n
        })
        .collect()
}

#[test]
fn the_counter_counts() {
    let (v, n) = allocations_during(|| vec![0u8; 100]);
    assert_eq!((v.len(), n), (100, 1));
    let (v, n) = allocations_during(|| {
        let mut v: Vec<u64> = Vec::new();
        for k in 0..100 {
            v.push(k);
        }
        v
    });
    assert!(v.len() == 100 && n >= 2, "growth by push: {n} allocation calls");
    let mut keep = Vec::with_capacity(100);
    let ((), n) = allocations_during(|| keep.extend(0..100u32));
    assert_eq!((keep.len(), n), (100, 0));
}

#[test]
fn full_frame_detection_allocates_nothing_after_warm_up() {
    let stars = field_stars();
    let frames = detection_frames(&stars);
    let mut bad = Vec::new();
    for method in [Method::Roi, Method::Iwc, Method::Fit] {
        for local in [None, Some(64)] {
            let counts = detect_counts(detect_config(method, local), &frames);
            println!(
                "detect_into {} local_background_cell_px={local:?}: allocations per frame {counts:?}",
                method.name()
            );
            if counts.iter().any(|&n| n != 0) {
                bad.push(format!("{} local={local:?}: {counts:?}", method.name()));
            }
        }
    }
    assert!(bad.is_empty(), "allocations after warm-up: {bad:?}");
}

#[test]
fn the_first_detection_allocates_and_a_larger_frame_grows_the_buffers_once() {
    // Documents the warm-up: the first call of a fresh detector allocates; so does the first call after the
    // frame size grows; the next call of that size does not.
    let stars = field_stars();
    let frames = detection_frames(&stars);
    let mut det = Detector::new(detect_config(Method::Iwc, None)).unwrap();
    let mut out = Detections::default();
    let small = Frame::new(&frames[0], 512, 512, W).unwrap();
    let ((), first) = allocations_during(|| det.detect_into(&small, &mut out));
    assert!(first > 0);
    let ((), again) = allocations_during(|| det.detect_into(&small, &mut out));
    assert_eq!(again, 0);
    let full = Frame::contiguous(&frames[1], W, W).unwrap();
    det.detect_into(&full, &mut out);
    let full2 = Frame::contiguous(&frames[2], W, W).unwrap();
    let ((), n) = allocations_during(|| det.detect_into(&full2, &mut out));
    assert_eq!(n, 0);
}

#[test]
fn windowed_centroiding_allocates_nothing_after_warm_up() {
    let stars = field_stars();
    let frames = detection_frames(&stars);
    // Windows around the true positions offset by up to 2 px, as a tracker's predictions would be, plus one
    // window off the frame and one on empty sky.
    let mut windows: Vec<Window> =
        stars.iter().map(|s| Window::around(s.x_px + 1.3, s.y_px - 0.8, 21).unwrap()).collect();
    windows.push(Window { x0: -50, y0: 10, width: 21, height: 21 });
    windows.push(Window::around(3.0, 3.0, 21).unwrap());
    for method in [Method::Roi, Method::Iwc, Method::Fit] {
        // No warm-up needed: the detector's stamp and border buffers are sized at construction, so even the
        // first call allocates nothing when the output has room for one result per window.
        let mut det = Detector::new(detect_config(method, None)).unwrap();
        let mut out: Vec<WindowResult> = Vec::with_capacity(windows.len());
        let f0 = Frame::contiguous(&frames[0], W, W).unwrap();
        let ((), first) = allocations_during(|| det.measure_windows(&f0, &windows, &mut out));
        assert_eq!(first, 0, "{}: first call, {first} allocations", method.name());
        for img in &frames[1..] {
            let f = Frame::contiguous(img, W, W).unwrap();
            let ((), n) = allocations_during(|| det.measure_windows(&f, &windows, &mut out));
            println!("measure_windows {} ({} windows): {n} allocations", method.name(), windows.len());
            assert_eq!(n, 0, "{}: {n} allocations", method.name());
            let measured = out.iter().filter(|r| r.status == WindowStatus::Measured).count();
            assert!(measured >= stars.len() - 2, "{}: {measured} measured", method.name());
            assert_eq!(out[stars.len()].status, WindowStatus::OutsideFrame);
        }
        // The run-time-typed entry point (used by the tracker) is the same.
        let any = AnyFrame::U16(Frame::contiguous(&frames[1], W, W).unwrap());
        let ((), n) = allocations_during(|| det.measure_windows_any(&any, &windows, &mut out));
        assert_eq!(n, 0, "{} any: {n} allocations", method.name());
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Tracking.

const DT: f64 = 0.1;
/// Electrons of a V = 6 star (16-bit ADC and a deep well, so the brightest stars of the field do not saturate).
const E_V6: f64 = 1500.0;

fn catalog() -> Arc<Catalog> {
    let p = concat!(env!("CARGO_MANIFEST_DIR"), "/../../python/startrack/data/hip_v7.5_j2027.stcat");
    Arc::new(Catalog::open(p).unwrap())
}

fn camera() -> Camera {
    let f = focal_length_px_from_fov(20.0 * DEG, W as f64).unwrap();
    Camera::new(CameraParams::pinhole(W as u32, W as u32, f)).unwrap()
}

fn slew(k: usize) -> UnitQuaternion<f64> {
    let q0 = cam_from_icrs_from_pointing(&Pointing { ra_rad: 83.0 * DEG, dec_rad: -5.0 * DEG, roll_rad: 20.0 * DEG })
        .unwrap();
    let omega = Vector3::new(0.2, -0.1, 0.3) * DEG;
    UnitQuaternion::from_scaled_axis(-omega * (k as f64 * DT)) * q0
}

/// Frames `0..n` of a constant-rate slew over the real catalog (V <= 8 drawn), rendered by the simulator.
fn tracking_frames(cat: &Catalog, cam: &Camera, n: usize) -> Vec<Vec<u16>> {
    let params = SensorParams { adc_bits: 16, full_well_e: 200_000.0, ..SensorParams::default() };
    let sensor = Sensor::new(params, W as u32, W as u32, 5).unwrap();
    let mut sim = Simulator::new(sensor, Box::new(GaussianPsf::new(1.0).unwrap())).unwrap();
    (0..n)
        .map(|k| {
            let stars: Vec<Star> = stars_in_field(cat, cam, &slew(k), Some(8.0))
                .unwrap()
                .iter()
                .map(|s| {
                    let e = E_V6 * 10f64.powf(-0.4 * (f64::from(s.mag_v) - 6.0));
                    Star::new(u64::from(s.hip), s.pixel[0], s.pixel[1], e)
                })
                .collect();
            sim.render(&stars, &RenderOptions::default(), 1000 + k as u64).unwrap().dn
        })
        .collect()
}

#[test]
fn a_tracking_step_allocates_nothing_in_steady_tracking() {
    // Frame 0 acquires (full-frame detection and the acquirer's buffers), frame 1 is the first tracking frame
    // (the field buffers and the window detector grow to the scene); every later step must allocate nothing.
    const N_WARM: usize = 2;
    const N: usize = N_WARM + 12;
    let cat = catalog();
    let cam = camera();
    let frames = tracking_frames(&cat, &cam, N);
    let coarse = UnitQuaternion::from_scaled_axis(Vector3::new(0.6, -0.8, 0.1).normalize() * 0.3 * DEG) * slew(0);
    let mut tcfg = TrackerConfig::default();
    tcfg.detect.gain_e_per_dn = Some(1.0);
    let mut acfg = PriorAcquirerConfig { prior: Some(coarse), ..Default::default() };
    acfg.detect.gain_e_per_dn = Some(1.0);
    let mut tr = Tracker::new(tcfg, cat.clone(), cam, PriorAcquirer::new(acfg).unwrap()).unwrap();
    let mut counts = Vec::new();
    for (k, img) in frames.iter().enumerate() {
        let frame = AnyFrame::U16(Frame::contiguous(img, W, W).unwrap());
        let (out, n) = allocations_during(|| tr.step(&frame, k as f64 * DT));
        let out = out.unwrap();
        let want = if k == 0 { TrackState::Acquired } else { TrackState::Tracking };
        assert_eq!(out.state, want, "frame {k}: {:?}", out.failure);
        assert!(k == 0 || out.n_matched >= 12, "frame {k}: {} matched", out.n_matched);
        let err = out.cam_from_icrs.unwrap().angle_to(&slew(k));
        assert!(err < 60.0 * ARCSEC, "frame {k}: attitude error {:.1}\"", err / ARCSEC);
        counts.push(n);
    }
    println!("Tracker::step allocations per frame (0 = acquisition, then tracking): {counts:?}");
    assert!(counts[0] > 0, "the acquisition (full-frame detection, first use) allocates");
    assert!(counts[N_WARM..].iter().all(|&n| n == 0), "allocations per step, frames 0..{N}: {counts:?}");
}
