//! Tracking mode on synthetic sequences: the real onboard catalog projected with `field.rs`, analytic
//! pixel-integrated Gaussian stars, Gaussian read noise, in 1024 x 1024 u16 frames at 10 Hz.
//!
//! Every test checks the invariant that no valid output is wrong: the boresight error of every `Acquired` /
//! `Tracking` output is below `MAX_CROSS_ERR` and the total rotation error below `MAX_TOTAL_ERR`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use startrack::attitude::pointing::{Pointing, cam_from_icrs_from_pointing};
use startrack::camera::{Camera, CameraParams, focal_length_px_from_fov};
use startrack::catalog::Catalog;
use startrack::detect::image::{AnyFrame, Frame};
use startrack::field::stars_in_field;
use startrack::identify::{IndexParams, PatternIndex, SolveParams};
use startrack::track::{
    AcquireContext, AcquireOutcome, Acquirer, LostInSpaceAcquirer, PriorAcquirer, PriorAcquirerConfig, TrackFailure,
    TrackOutput, TrackState, Tracker, TrackerConfig,
};
use startrack::units::{ARCSEC, DEG, angle_between};

const W: usize = 1024;
const DT: f64 = 0.1;
const MAX_CROSS_ERR: f64 = 5.0 * ARCSEC;
const MAX_TOTAL_ERR: f64 = 60.0 * ARCSEC;
const BACKGROUND_DN: f64 = 100.0;
const READ_NOISE_DN: f64 = 3.0;
const PSF_SIGMA_PX: f64 = 1.0;
/// Total DN of a V = 6 star.
const FLUX_V6_DN: f64 = 6000.0;

fn catalog() -> Arc<Catalog> {
    let p = concat!(env!("CARGO_MANIFEST_DIR"), "/../../python/startrack/data/hip_v7.5_j2027.stcat");
    Arc::new(Catalog::open(p).unwrap())
}

fn camera() -> Camera {
    let f = focal_length_px_from_fov(20.0 * DEG, W as f64).unwrap();
    Camera::new(CameraParams::pinhole(W as u32, W as u32, f)).unwrap()
}

fn q0() -> UnitQuaternion<f64> {
    cam_from_icrs_from_pointing(&Pointing { ra_rad: 83.0 * DEG, dec_rad: -5.0 * DEG, roll_rad: 20.0 * DEG }).unwrap()
}

/// Extra things drawn into a frame.
#[derive(Default, Clone)]
struct Extras {
    /// Cosmic-ray hits: (x, y, DN), spread over one pixel and a quarter on its right neighbour.
    hits: Vec<(f64, f64, f64)>,
    /// HIP numbers not drawn (hidden stars).
    hidden: Vec<u32>,
    /// Lens cap: no stars at all.
    cap: bool,
}

fn erf_cdf(a: f64) -> f64 {
    0.5 * (1.0 + libm::erf(a / (std::f64::consts::SQRT_2 * PSF_SIGMA_PX)))
}

/// Renders the catalog at attitude `q` (V <= 8) plus `extras`, with read noise from `seed`.
fn render(cat: &Catalog, cam: &Camera, q: &UnitQuaternion<f64>, extras: &Extras, seed: u64) -> Vec<u16> {
    let mut img = vec![BACKGROUND_DN; W * W];
    if !extras.cap {
        for s in stars_in_field(cat, cam, q, Some(8.0)).unwrap() {
            if extras.hidden.contains(&s.hip) {
                continue;
            }
            let flux = FLUX_V6_DN * 10f64.powf(-0.4 * (f64::from(s.mag_v) - 6.0));
            let (cx, cy) = (s.pixel[0], s.pixel[1]);
            let (i0, i1) = ((cx - 6.0).floor().max(0.0) as usize, ((cx + 6.0).ceil() as usize).min(W));
            let (j0, j1) = ((cy - 6.0).floor().max(0.0) as usize, ((cy + 6.0).ceil() as usize).min(W));
            for j in j0..j1 {
                let fy = erf_cdf(j as f64 + 1.0 - cy) - erf_cdf(j as f64 - cy);
                for i in i0..i1 {
                    let fx = erf_cdf(i as f64 + 1.0 - cx) - erf_cdf(i as f64 - cx);
                    img[j * W + i] += flux * fx * fy;
                }
            }
        }
    }
    for &(x, y, dn) in &extras.hits {
        let (i, j) = (x as usize, y as usize);
        img[j * W + i] += dn;
        img[j * W + i + 1] += 0.25 * dn;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = Normal::new(0.0, 1.0).unwrap();
    img.iter()
        .map(|&m| {
            // Shot noise (gain 1 e-/DN) above the background, plus read noise.
            let sig = ((m - BACKGROUND_DN).max(0.0) + READ_NOISE_DN * READ_NOISE_DN).sqrt();
            (m + sig * n.sample(&mut rng)).round().clamp(0.0, 65535.0) as u16
        })
        .collect()
}

fn tracker(cat: &Arc<Catalog>, prior: UnitQuaternion<f64>) -> Tracker<PriorAcquirer> {
    let mut tcfg = TrackerConfig::default();
    tcfg.detect.gain_e_per_dn = Some(1.0);
    let mut acfg = PriorAcquirerConfig { prior: Some(prior), ..Default::default() };
    acfg.detect.gain_e_per_dn = Some(1.0);
    Tracker::new(tcfg, cat.clone(), camera(), PriorAcquirer::new(acfg).unwrap()).unwrap()
}

/// A coarse prior: the truth rotated by 0.3 deg about a tilted axis (what a sun sensor might give).
fn coarse(q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(Vector3::new(0.6, -0.8, 0.1).normalize() * 0.3 * DEG) * q
}

/// Boresight error and total rotation error of an output against the truth.
fn errors(out: &TrackOutput, truth: &UnitQuaternion<f64>) -> (f64, f64) {
    let q = out.cam_from_icrs.expect("a valid output has an attitude");
    let b_est = q.inverse_transform_vector(&Vector3::z());
    let b_true = truth.inverse_transform_vector(&Vector3::z());
    (angle_between(&b_est, &b_true), q.angle_to(truth))
}

fn check_valid(out: &TrackOutput, truth: &UnitQuaternion<f64>, k: usize) {
    if out.is_valid() {
        let (cross, total) = errors(out, truth);
        assert!(
            cross < MAX_CROSS_ERR && total < MAX_TOTAL_ERR,
            "frame {k}: {:?} wrong attitude reported valid: boresight {:.2}\", total {:.2}\"",
            out.state,
            cross / ARCSEC,
            total / ARCSEC
        );
        assert!(out.covariance_cam_rad2.iter().all(|v| v.is_finite()));
    } else {
        assert!(out.state == TrackState::Coasting || out.cam_from_icrs.is_none());
    }
}

/// Runs a sequence with attitude `truth(k)`, frame extras `extras(k)`; returns outputs.
fn run(
    n: usize,
    truth: &dyn Fn(usize) -> UnitQuaternion<f64>,
    extras: &dyn Fn(usize) -> Extras,
    inspect: impl FnMut(usize, &Tracker<PriorAcquirer>, &TrackOutput),
) -> Vec<TrackOutput> {
    let cat = catalog();
    let mut tr = tracker(&cat, coarse(&truth(0)));
    run_with(&mut tr, n, truth, extras, inspect)
}

/// [`run`] with a given tracker (any acquirer).
fn run_with<A: Acquirer>(
    tr: &mut Tracker<A>,
    n: usize,
    truth: &dyn Fn(usize) -> UnitQuaternion<f64>,
    extras: &dyn Fn(usize) -> Extras,
    mut inspect: impl FnMut(usize, &Tracker<A>, &TrackOutput),
) -> Vec<TrackOutput> {
    let cat = catalog();
    let cam = camera();
    let mut outs = Vec::new();
    for k in 0..n {
        let q = truth(k);
        let img = render(&cat, &cam, &q, &extras(k), 1000 + k as u64);
        let frame = Frame::contiguous(&img, W, W).unwrap();
        let out = tr.step(&AnyFrame::U16(frame), k as f64 * DT).unwrap();
        check_valid(&out, &q, k);
        inspect(k, tr, &out);
        outs.push(out);
    }
    outs
}

fn slew_omega() -> Vector3<f64> {
    Vector3::new(0.2, -0.1, 0.3) * DEG
}

fn slew(k: usize) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(-slew_omega() * (k as f64 * DT)) * q0()
}

#[test]
fn converges_and_follows_a_constant_rate_slew() {
    let mut seen_first = Vec::new();
    let mut seen_last = Vec::new();
    let outs = run(60, &slew, &|_| Extras::default(), |k, tr, _| {
        let ids: Vec<u32> = tr.tracked_stars().iter().filter(|s| s.matched).map(|s| s.hip).collect();
        if k == 1 {
            seen_first = ids;
        } else if k == 59 {
            seen_last = ids;
        }
    });
    assert_eq!(outs[0].state, TrackState::Acquired);
    for (k, o) in outs.iter().enumerate().skip(1) {
        assert_eq!(o.state, TrackState::Tracking, "frame {k}: {:?}", o.failure);
        assert!(o.n_matched >= 12, "frame {k}: {} matched", o.n_matched);
    }
    // Rate converged.
    for o in &outs[20..] {
        assert!((o.omega_cam_rad_s - slew_omega()).norm() < 0.01 * DEG, "rate {:?}", o.omega_cam_rad_s / DEG);
    }
    // Cross-boresight accuracy close to the reported covariance: RMS over the run within 3x the mean sigma.
    let (mut e2, mut s2) = (0.0, 0.0);
    for (k, o) in outs.iter().enumerate().skip(1) {
        let (cross, _) = errors(o, &slew(k));
        e2 += cross * cross;
        s2 += o.covariance_cam_rad2[(0, 0)] + o.covariance_cam_rad2[(1, 1)];
    }
    assert!(e2.sqrt() < 3.0 * s2.sqrt(), "rms {} vs sigma {}", e2.sqrt() / ARCSEC, s2.sqrt() / ARCSEC);
    // The field moved by ~2 deg: stars left and stars entered.
    assert!(seen_first.iter().any(|h| !seen_last.contains(h)), "no star left");
    assert!(seen_last.iter().any(|h| !seen_first.contains(h)), "no star entered");
}

#[test]
fn cosmic_ray_next_to_a_predicted_star_is_not_matched() {
    let cat = catalog();
    let cam = camera();
    // The tracked stars at frame 10: put a hit 3 px to the right of the 3 brightest (charge ~ the star's).
    let field = stars_in_field(&cat, &cam, &slew(10), Some(7.0)).unwrap();
    let targets: Vec<_> = field.iter().filter(|s| s.mag_v > 4.0).take(3).copied().collect();
    let hits: Vec<(f64, f64, f64)> = targets
        .iter()
        .map(|s| (s.pixel[0] + 3.0, s.pixel[1], 3.0 * FLUX_V6_DN * 10f64.powf(-0.4 * (f64::from(s.mag_v) - 6.0))))
        .collect();
    let hits_c = hits.clone();
    let mut checked = 0;
    let mut rejected = 0;
    let outs = run(
        16,
        &slew,
        &|k| Extras { hits: if k == 10 { hits_c.clone() } else { vec![] }, ..Default::default() },
        |k, tr, _| {
            if k == 10 {
                for t in &targets {
                    if let Some(s) = tr.tracked_stars().iter().find(|s| s.hip == t.hip) {
                        let (dx, dy) = (s.measured_px[0] - t.pixel[0], s.measured_px[1] - t.pixel[1]);
                        // Matched only if the measurement is the star itself, not the hit or a blend.
                        assert!(!s.matched || dx.hypot(dy) < 0.3, "HIP {} matched {:.2} px off", t.hip, dx.hypot(dy));
                        checked += 1;
                        rejected += usize::from(!s.matched);
                    }
                }
            }
        },
    );
    assert!(checked >= 2, "targets not tracked");
    assert!(rejected >= 1, "the hits disturbed no window: the test tests nothing");
    assert_eq!(outs[10].state, TrackState::Tracking);
    assert!(outs[11..].iter().all(|o| o.state == TrackState::Tracking));
}

#[test]
fn a_star_hidden_for_a_few_frames_is_dropped_then_picked_up() {
    let cat = catalog();
    let cam = camera();
    let hidden = stars_in_field(&cat, &cam, &slew(10), Some(7.0)).unwrap()[0].hip;
    let mut matched = [false; 25];
    let outs = run(
        25,
        &slew,
        &|k| Extras { hidden: if (10..15).contains(&k) { vec![hidden] } else { vec![] }, ..Default::default() },
        |k, tr, _| {
            matched[k] = tr.tracked_stars().iter().any(|s| s.hip == hidden && s.matched);
        },
    );
    assert!(outs[1..].iter().all(|o| o.state == TrackState::Tracking));
    assert!(matched[9]);
    assert!(matched[10..15].iter().all(|m| !m));
    assert!(matched[16], "hidden star not picked up again");
}

#[test]
fn sudden_rate_change_beyond_the_windows_loses_and_reacquires() {
    let k_change = 15;
    let omega2 = Vector3::new(0.0, 3.0, 0.5) * DEG; // 0.3 deg = 15 px per frame, windows are a few px
    let truth = move |k: usize| {
        if k <= k_change {
            slew(k)
        } else {
            UnitQuaternion::from_scaled_axis(-omega2 * ((k - k_change) as f64 * DT)) * slew(k_change)
        }
    };
    let outs = run(40, &truth, &|_| Extras::default(), |_, _, _| {});
    assert!(outs[1..=k_change].iter().all(|o| o.state == TrackState::Tracking));
    assert!(!outs[k_change + 1].is_valid(), "{:?}", outs[k_change + 1].state);
    let back = outs.iter().skip(k_change + 1).position(|o| o.state == TrackState::Acquired).expect("reacquired");
    assert!(back <= 6, "reacquired only after {back} frames");
    // Tracking resumes and learns the new rate.
    assert!(
        outs[30..].iter().all(|o| o.state == TrackState::Tracking),
        "{:?}",
        outs[30..].iter().map(|o| o.state).collect::<Vec<_>>()
    );
    assert!((outs[39].omega_cam_rad_s - omega2).norm() < 0.02 * DEG);
}

#[test]
fn lens_cap_loses_with_no_valid_attitude_then_recovers() {
    let outs = run(30, &slew, &|k| Extras { cap: (10..16).contains(&k), ..Default::default() }, |_, _, _| {});
    assert!(outs[1..10].iter().all(|o| o.state == TrackState::Tracking));
    assert!(outs[10..16].iter().all(|o| !o.is_valid()));
    assert!(outs[10..16].iter().any(|o| o.state == TrackState::Lost));
    assert!(outs[12..16].iter().all(|o| o.cam_from_icrs.is_none()));
    assert_eq!(outs[16].state, TrackState::Acquired);
    assert!(outs[17..].iter().all(|o| o.state == TrackState::Tracking));
}

#[test]
fn bad_inputs_are_errors() {
    let cat = catalog();
    let mut tr = tracker(&cat, q0());
    let img = vec![0u16; 100 * 100];
    let small = Frame::contiguous(&img, 100, 100).unwrap();
    assert!(tr.step(&AnyFrame::U16(small), 0.0).is_err());
    let img = render(&cat, &camera(), &q0(), &Extras::default(), 1);
    let f = Frame::contiguous(&img, W, W).unwrap();
    assert!(tr.step(&AnyFrame::U16(f), f64::NAN).is_err());
    assert!(tr.step(&AnyFrame::U16(f), 1.0).is_ok());
    let bad = TrackerConfig { max_window_px: 8, ..Default::default() };
    assert!(
        Tracker::new(bad, cat.clone(), camera(), PriorAcquirer::new(PriorAcquirerConfig::default()).unwrap()).is_err()
    );
}

/// A repeated frame (a stale buffer sent again with a new time stamp) and a time stamp that is not after the
/// previous one are outcomes, not valid attitudes, and leave the tracker as it was: the next real frame tracks.
#[test]
fn stale_frames_and_bad_time_stamps_are_rejected() {
    let cat = catalog();
    let mut tr = tracker(&cat, q0());
    let frames: Vec<Vec<u16>> =
        (0..4).map(|k| render(&cat, &camera(), &slew(k), &Extras::default(), k as u64)).collect();
    let step = |tr: &mut Tracker<PriorAcquirer>, k: usize, t: f64| {
        tr.step(&AnyFrame::U16(Frame::contiguous(&frames[k], W, W).unwrap()), t).unwrap()
    };
    assert!(step(&mut tr, 0, 0.0).is_valid());
    assert!(step(&mut tr, 1, DT).is_valid());
    let stale = step(&mut tr, 1, 2.0 * DT);
    assert_eq!(stale.state, TrackState::Rejected);
    assert_eq!(stale.failure, Some(TrackFailure::StaleFrame));
    assert!(!stale.is_valid() && stale.cam_from_icrs.is_none());
    let back = step(&mut tr, 2, 0.5 * DT);
    assert_eq!(back.state, TrackState::Rejected);
    assert_eq!(back.failure, Some(TrackFailure::TimeNotIncreasing { previous_s: DT }));
    let same = step(&mut tr, 2, DT);
    assert_eq!(same.failure, Some(TrackFailure::TimeNotIncreasing { previous_s: DT }));
    // The tracker is as it was: the next frames track, at their true attitudes.
    for k in 2..4 {
        let out = step(&mut tr, k, k as f64 * DT);
        assert_eq!(out.state, TrackState::Tracking, "frame {k}");
        let err =
            angle_between(&(out.cam_from_icrs.unwrap().inverse() * Vector3::z()), &(slew(k).inverse() * Vector3::z()));
        assert!(err < 10.0 * ARCSEC, "frame {k}: {} arcsec", err / ARCSEC);
    }
}

/// A tracker with no prior at all: acquisition by the lost-in-space solver.
fn lis_tracker(cat: &Arc<Catalog>) -> Tracker<LostInSpaceAcquirer> {
    let mut tcfg = TrackerConfig::default();
    tcfg.detect.gain_e_per_dn = Some(1.0);
    let index = PatternIndex::build(cat, &IndexParams::for_fov_range(15.0 * DEG, 25.0 * DEG)).unwrap();
    let mut detect = tcfg.detect;
    detect.max_stars = 40;
    let params = SolveParams { max_candidates: 20_000, ..SolveParams::default() };
    let acquirer = LostInSpaceAcquirer::new(detect, Arc::new(index), params).unwrap();
    acquirer.check_catalog(cat).unwrap();
    Tracker::new(tcfg, cat.clone(), camera(), acquirer).unwrap()
}

#[test]
fn lost_in_space_acquires_without_a_prior_and_reacquires_after_a_jump_and_a_lens_cap() {
    let cat = catalog();
    let mut tr = lis_tracker(&cat);
    // The slew, then at frame 12 the spacecraft is somewhere else entirely (40 deg away: no prediction or prior
    // could follow), then a lens cap at frames 20-23.
    let jump = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, 0.9, -0.2).normalize() * 40.0 * DEG);
    let truth = move |k: usize| if k < 12 { slew(k) } else { slew(k) * jump };
    let outs =
        run_with(&mut tr, 30, &truth, &|k| Extras { cap: (20..24).contains(&k), ..Default::default() }, |_, _, _| {});
    assert_eq!(outs[0].state, TrackState::Acquired, "first frame acquired with no prior");
    assert!(outs[1..12].iter().all(|o| o.state == TrackState::Tracking));
    assert!(!outs[12].is_valid(), "the jump cannot be tracked");
    let back = (12..20).find(|&k| outs[k].state == TrackState::Acquired).expect("reacquired after the jump");
    assert!(back <= 15, "reacquired at frame {back}");
    assert!(outs[20..24].iter().all(|o| !o.is_valid()));
    assert_eq!(outs[24].state, TrackState::Acquired, "reacquired on the first clear frame after the cap");
    assert!(outs[25..].iter().all(|o| o.state == TrackState::Tracking));
}

/// A `side` x `side` frame of the catalog at `q` (V <= 8, 20000 DN at V = 6, PSF sigma 1 px) on a background of
/// 100 DN with a fixed +-2 DN pattern: the small, dense sensor of the `track` fuzz target.
fn render_small(cat: &Catalog, cam: &Camera, q: &UnitQuaternion<f64>, side: usize) -> Vec<u16> {
    let mut img: Vec<f64> = (0..side * side).map(|k| 100.0 + ((k * 7919) % 5) as f64 - 2.0).collect();
    for s in stars_in_field(cat, cam, q, Some(8.0)).unwrap() {
        let flux = 20000.0 * 10f64.powf(-0.4 * (f64::from(s.mag_v) - 6.0));
        let (cx, cy) = (s.pixel[0], s.pixel[1]);
        for j in (cy - 5.0).max(0.0) as usize..((cy + 5.0) as usize).min(side) {
            let fy = erf_cdf(j as f64 + 1.0 - cy) - erf_cdf(j as f64 - cy);
            for i in (cx - 5.0).max(0.0) as usize..((cx + 5.0) as usize).min(side) {
                img[j * side + i] += flux * fy * (erf_cdf(i as f64 + 1.0 - cx) - erf_cdf(i as f64 - cx));
            }
        }
    }
    img.iter().map(|&v| v.round().clamp(0.0, 65535.0) as u16).collect()
}

/// A guard for the chance test the `track` fuzz target led to (`acquire.rs`, its unit test has the fuzzer's
/// numbers): on a small dense sensor (256 px, 12 deg, ~140 detections) with every detection in the vote and
/// priors from elsewhere on the sky nothing wrong is acquired, and a good prior still acquires.
#[test]
fn dense_detections_and_a_wrong_prior_acquire_nothing_wrong() {
    let cat = catalog();
    let side = 256;
    let f = focal_length_px_from_fov(12.0 * DEG, side as f64).unwrap();
    let cam = Camera::new(CameraParams::pinhole(side as u32, side as u32, f)).unwrap();
    let mut wrongly_acquired = Vec::new();
    for k in 0..60u32 {
        let t = f64::from(k);
        let at = |ra: f64, dec: f64, roll: f64| {
            cam_from_icrs_from_pointing(&Pointing { ra_rad: ra * DEG, dec_rad: dec * DEG, roll_rad: roll * DEG })
                .unwrap()
        };
        let truth = at((37.0 * t) % 360.0, -70.0 + (23.0 * t) % 140.0, (53.0 * t) % 360.0 - 180.0);
        let prior = at((101.0 * t + 90.0) % 360.0, 70.0 - (31.0 * t) % 140.0, (13.0 * t) % 360.0 - 180.0);
        let img = render_small(&cat, &cam, &truth, side);
        let frame = AnyFrame::U16(Frame::contiguous(&img, side, side).unwrap());
        let mut cfg = PriorAcquirerConfig { prior: Some(prior), max_detections: 139, ..Default::default() };
        cfg.detect.gain_e_per_dn = Some(1.0);
        let ctx = AcquireContext { catalog: &cat, camera: &cam, time_s: 0.0, hint: None };
        if let AcquireOutcome::Acquired(a) = PriorAcquirer::new(cfg).unwrap().acquire(&frame, &ctx) {
            let err = a.estimate.cam_from_icrs.angle_to(&truth);
            if err > 1.0 * DEG {
                wrongly_acquired.push((k, err / DEG, a.estimate.n_stars));
            }
        }
        if k == 0 {
            let good = PriorAcquirerConfig { prior: Some(coarse(&truth)), ..cfg };
            match PriorAcquirer::new(good).unwrap().acquire(&frame, &ctx) {
                AcquireOutcome::Acquired(a) => assert!(a.estimate.cam_from_icrs.angle_to(&truth) < 0.05 * DEG),
                other => panic!("good prior: {other:?}"),
            }
        }
    }
    assert!(wrongly_acquired.is_empty(), "wrong attitudes acquired (trial, error deg, matches): {wrongly_acquired:?}");
}
