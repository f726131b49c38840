//! Trust campaign on hostile centroid sets: an attitude reported as solved must be right within its covariance.
//!
//! The generator (issue 10, item 2, or harder): frames from 640x480 to 2048x1536, FOV 10-20 deg across the width,
//! catalog stars down to V 5.5-7.0 of which 20-50 % are dropped, centroid noise 0-1 px (the true sigma given to the
//! solver in half the trials), false stars up to a third of the list at random ranks, 0-3 "planets" at the head of
//! the brightness list, the camera known in a quarter of the trials (FOV estimate within 1 % otherwise), and a
//! quarter of the pointings within 4 deg of the Pleiades or of Mizar/Alcor (a cluster, a double).
//!
//! Gross: solved but boresight more than 3 arcmin off, roll more than 0.5 deg off, or an error of 5 sigma or more
//! about any camera axis of the reported covariance.
//!
//! `cargo test -p startrack --release --test trust` runs the CI slice (2,000 trials); the full campaign is
//! `STARTRACK_TRUST_TRIALS=100000 STARTRACK_TRUST_SEED=1 cargo test -p startrack --release --test trust -- \
//! --ignored --nocapture campaign` (one line of summary, the worst trials with their seeds).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::neg_cmp_op_on_partial_ord, missing_docs)]

mod common_identify;

use common_identify::*;
use nalgebra::{UnitQuaternion, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use startrack::attitude::{Pointing, cam_from_icrs_from_pointing};
use startrack::camera::{Camera, CameraParams, focal_length_px_from_fov};
use startrack::field::stars_in_field;
use startrack::identify::{Optics, SolveOutcome, SolveParams, Solver};
use startrack::units::{ARCMIN, DEG, angle_between};

/// One hostile centroid set and its truth.
struct Trial {
    width: u32,
    height: u32,
    fov_rad: f64,
    camera: Camera,
    known_camera: bool,
    truth: UnitQuaternion<f64>,
    xy: Vec<[f64; 2]>,
    sigma_px: Option<Vec<f64>>,
}

fn hostile(seed: u64) -> Trial {
    let mut r = rng(seed);
    let sizes = [(640, 480), (1024, 768), (1280, 960), (2048, 1536)];
    let (width, height) = sizes[r.random_range(0..sizes.len())];
    let fov_rad = r.random_range(10.0..20.0) * DEG;
    let f = focal_length_px_from_fov(fov_rad, f64::from(width)).unwrap();
    let camera = Camera::new(CameraParams::pinhole(width, height, f)).unwrap();
    let truth = match r.random_range(0..8) {
        0 => near(&mut r, 56.75, 24.12),  // the Pleiades
        1 => near(&mut r, 200.98, 54.93), // Mizar and Alcor
        _ => random_attitude(&mut r),
    };
    let v_limit = r.random_range(5.5..7.0);
    let drop = r.random_range(0.2..0.5);
    let noise_px: f64 = r.random_range(0.0..1.0);
    let pn = Normal::new(0.0, noise_px.max(1e-12)).unwrap();
    let stars = stars_in_field(catalog(), &camera, &truth, None).unwrap();
    let mut xy: Vec<[f64; 2]> = Vec::new();
    for s in &stars {
        if f64::from(s.mag_v) > v_limit || r.random_range(0.0..1.0) < drop {
            continue;
        }
        xy.push([s.pixel[0] + pn.sample(&mut r), s.pixel[1] + pn.sample(&mut r)]);
    }
    let n_false = r.random_range(0..=xy.len() / 3 + 1);
    for _ in 0..n_false {
        let rank = r.random_range(0..=xy.len());
        xy.insert(rank, [r.random_range(0.0..f64::from(width)), r.random_range(0.0..f64::from(height))]);
    }
    for _ in 0..r.random_range(0..=3) {
        xy.insert(0, [r.random_range(0.0..f64::from(width)), r.random_range(0.0..f64::from(height))]);
    }
    xy.truncate(r.random_range(30..=100));
    let sigma_px = r.random_bool(0.5).then(|| vec![noise_px.max(0.01); xy.len()]);
    let known_camera = r.random_bool(0.25);
    Trial { width, height, fov_rad, camera, known_camera, truth, xy, sigma_px }
}

/// A random attitude whose boresight lies within 4 deg of (ra, dec), random roll.
fn near(r: &mut ChaCha8Rng, ra_deg: f64, dec_deg: f64) -> UnitQuaternion<f64> {
    let d = r.random_range(0.0..4.0);
    let a = r.random_range(0.0..360.0f64) * DEG;
    let dec = dec_deg + d * a.sin();
    let ra = ra_deg + d * a.cos() / (dec_deg * DEG).cos();
    let p = Pointing {
        ra_rad: (ra * DEG).rem_euclid(std::f64::consts::TAU),
        dec_rad: dec * DEG,
        roll_rad: r.random_range(-180.0..180.0) * DEG,
    };
    cam_from_icrs_from_pointing(&p).unwrap()
}

/// The trial's optics: its camera, or its FOV within 1 %.
fn optics_of(t: &Trial) -> Optics<'_> {
    if t.known_camera {
        Optics::Camera(&t.camera)
    } else {
        Optics::Fov {
            width_px: t.width,
            height_px: t.height,
            fov_estimate_rad: t.fov_rad,
            fov_max_error_rad: 0.01 * t.fov_rad,
        }
    }
}

/// The outcome of one trial: `None` unsolved, else (boresight error rad, roll error rad, error / sigma per axis).
fn run(solver: &mut Solver, t: &Trial) -> Option<(f64, f64, Vector3<f64>)> {
    let optics = optics_of(t);
    let out = solver
        .solve(catalog(), index(), &t.xy, t.sigma_px.as_deref(), optics, &SolveParams::default(), &mut |_| false)
        .unwrap();
    let SolveOutcome::Solved(s) = out else { return None };
    let boresight = angle_between(&(s.cam_from_icrs.inverse() * Vector3::z()), &(t.truth.inverse() * Vector3::z()));
    let d = (s.cam_from_icrs * t.truth.inverse()).scaled_axis();
    let p = s.covariance_cam_rad2;
    let z = Vector3::new(d.x / p[(0, 0)].sqrt(), d.y / p[(1, 1)].sqrt(), d.z / p[(2, 2)].sqrt());
    Some((boresight, d.z.abs(), z))
}

fn is_gross(boresight: f64, roll: f64, z: &Vector3<f64>) -> bool {
    boresight > 3.0 * ARCMIN || roll > 0.5 * DEG || z.iter().any(|v| !(v.abs() < 5.0))
}

/// Summary of a campaign: (solved, gross, RMS of error / sigma per axis over the solved).
fn campaign(first_seed: u64, trials: u64) -> (usize, Vec<(u64, f64, f64, Vector3<f64>)>, Vector3<f64>) {
    let mut solver = Solver::new();
    let (mut solved, mut gross, mut ss) = (0usize, Vec::new(), Vector3::zeros());
    for seed in first_seed..first_seed + trials {
        let t = hostile(seed);
        if let Some((b, roll, z)) = run(&mut solver, &t) {
            solved += 1;
            ss += z.component_mul(&z);
            if is_gross(b, roll, &z) {
                gross.push((seed, b, roll, z));
            }
        }
    }
    let rms = (ss / solved.max(1) as f64).map(f64::sqrt);
    (solved, gross, rms)
}

/// CI slice: 2,000 hostile sets, no gross solution, error / sigma RMS within 0.8-1.25 per axis.
#[test]
fn hostile_centroid_sets_ci_slice() {
    let (solved, gross, rms) = campaign(1_000_000, 2000);
    eprintln!("solved {solved} / 2000, gross {}, error/sigma RMS {rms:?}", gross.len());
    assert!(gross.is_empty(), "gross: {gross:?}");
    assert!(solved >= 1200, "solved {solved}");
    for v in rms.iter() {
        assert!((0.8..1.25).contains(v), "error / sigma RMS {rms:?}");
    }
}

/// The full campaign (ignored: `STARTRACK_TRUST_TRIALS`, `STARTRACK_TRUST_SEED`).
#[test]
#[ignore]
fn campaign_full() {
    let env = |k: &str, d: u64| std::env::var(k).ok().and_then(|s| s.parse().ok()).unwrap_or(d);
    let trials = env("STARTRACK_TRUST_TRIALS", 100_000);
    let seed = env("STARTRACK_TRUST_SEED", 1) * 1_000_000_000;
    let t0 = std::time::Instant::now();
    let (solved, mut gross, rms) = campaign(seed, trials);
    println!(
        "trials {trials} (seeds {seed}..), solved {solved} ({:.1} %), gross {}, error/sigma RMS x {:.3} y {:.3} roll {:.3}, {:.1} s",
        100.0 * solved as f64 / trials as f64,
        gross.len(),
        rms.x,
        rms.y,
        rms.z,
        t0.elapsed().as_secs_f64()
    );
    gross.sort_by(|a, b| b.1.total_cmp(&a.1));
    for (s, b, roll, z) in gross.iter().take(20) {
        println!(
            "  seed {s}: boresight {:.1} arcsec, roll {:.1} arcsec, error/sigma {z:?}",
            b / ARCMIN * 60.0,
            roll / ARCMIN * 60.0
        );
    }
}

/// Replays one trial of the campaign (`STARTRACK_TRUST_REPLAY=SEED`) and prints what the solver did.
#[test]
#[ignore]
fn replay() {
    let Some(seed) = std::env::var("STARTRACK_TRUST_REPLAY").ok().and_then(|s| s.parse().ok()) else { return };
    let t = hostile(seed);
    let optics = optics_of(&t);
    let out = Solver::new()
        .solve(catalog(), index(), &t.xy, t.sigma_px.as_deref(), optics, &SolveParams::default(), &mut |_| false)
        .unwrap();
    println!(
        "seed {seed}: {}x{} fov {:.2} deg, known camera {}, {} centroids, sigma {:?}",
        t.width,
        t.height,
        t.fov_rad / DEG,
        t.known_camera,
        t.xy.len(),
        t.sigma_px.as_ref().map(|s| s[0])
    );
    if !t.known_camera {
        let known = Trial { known_camera: true, ..hostile(seed) };
        println!(
            "with the camera known: {:?}",
            run(&mut Solver::new(), &known).map(|(b, r, z)| (b / ARCMIN * 60.0, r / ARCMIN * 60.0, z))
        );
    }
    let SolveOutcome::Solved(s) = out else {
        println!("{out:?}");
        return;
    };
    let d = (s.cam_from_icrs * t.truth.inverse()).scaled_axis();
    let sig = s.covariance_cam_rad2.diagonal().map(f64::sqrt);
    println!(
        "error {:?} arcsec, sigma {:?} arcsec, {} matches, p_false {:e}, tried {}, f {:.1} (true {:.1}) k1 {:.4}",
        d / ARCMIN * 60.0,
        sig / ARCMIN * 60.0,
        s.matches.len(),
        s.false_match_probability,
        s.candidates_tried,
        s.focal_length_px,
        t.camera.params().focal_length_px,
        s.distortion_k1
    );
    let pixel_rad = s.fov_x_rad / f64::from(t.width);
    for m in &s.matches {
        println!(
            "  c{:3} HIP {:6} V {:.2} at ({:7.1}, {:7.1}) residual {:.2} px, {:.2} px from its true image",
            m.centroid_index,
            m.hip,
            catalog().mag_v()[m.catalog_index],
            m.pixel[0],
            m.pixel[1],
            m.residual_rad / pixel_rad,
            t.camera
                .ray_to_pixel(&(t.truth * catalog().v_icrs()[m.catalog_index]))
                .map_or(f64::NAN, |p| { (p[0] - m.pixel[0]).hypot(p[1] - m.pixel[1]) })
        );
    }
}
