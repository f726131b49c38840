//! Property and Monte Carlo tests of attitude determination (QUEST, its covariance, the SVD oracle).
//!
//! - noise-free recovery within 1e-9 rad over random rotations (including near 180 deg), 2..50 stars in a 5-40 deg
//!   field;
//! - QUEST equals the SVD oracle within 1e-10 rad on noisy inputs;
//! - the predicted covariance matches a Monte Carlo of 5,000 trials within 10 % per axis (fixed seed);
//! - arbitrary (also non-finite) inputs never panic and never give a non-unit attitude.
//!
//! Randomness lives in the tests only (dev-dependencies), seeded.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix3, Quaternion, Unit, UnitQuaternion, Vector3};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use startrack::attitude::{quest, quest_estimate, svd_attitude};
use startrack::units::{ARCSEC, DEG, angle_between};

/// A uniformly random rotation (Shoemake's method) from a seeded generator.
fn random_rotation(rng: &mut ChaCha8Rng) -> UnitQuaternion<f64> {
    let q = Quaternion::new(
        rng.sample::<f64, _>(StandardNormal),
        rng.sample::<f64, _>(StandardNormal),
        rng.sample::<f64, _>(StandardNormal),
        rng.sample::<f64, _>(StandardNormal),
    );
    UnitQuaternion::new_normalize(q)
}

/// `n` camera-frame unit vectors uniformly placed in a square field `fov_rad` wide, whose largest pairwise
/// separation is at least a quarter of the field (so that two stars are never the whole, coincident, pattern).
fn stars_in_field(rng: &mut ChaCha8Rng, n: usize, fov_rad: f64) -> Vec<Vector3<f64>> {
    loop {
        let h = (0.5 * fov_rad).tan();
        let v: Vec<_> =
            (0..n).map(|_| Vector3::new(rng.random_range(-h..h), rng.random_range(-h..h), 1.0).normalize()).collect();
        let spread = v.iter().flat_map(|a| v.iter().map(move |b| angle_between(a, b))).fold(0.0, f64::max);
        if spread >= 0.25 * fov_rad {
            return v;
        }
    }
}

/// `b` displaced perpendicular to itself by isotropic Gaussian noise of `sigma` rad per axis, renormalised.
fn perturb(rng: &mut ChaCha8Rng, b: &Vector3<f64>, sigma: f64) -> Vector3<f64> {
    let e1 = b.cross(&if b.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() }).normalize();
    let e2 = b.cross(&e1);
    let (n1, n2): (f64, f64) = (rng.sample(StandardNormal), rng.sample(StandardNormal));
    (b + sigma * (n1 * e1 + n2 * e2)).normalize()
}

/// A scenario: attitude, catalog vectors, noise-free camera vectors.
struct Scene {
    truth: UnitQuaternion<f64>,
    v_icrs: Vec<Vector3<f64>>,
    v_cam: Vec<Vector3<f64>>,
}

fn scene(seed: u64, n: usize, fov_deg: f64, near_half_turn: Option<f64>) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let truth = match near_half_turn {
        None => random_rotation(&mut rng),
        Some(delta) => {
            let axis = Unit::new_normalize(random_rotation(&mut rng) * Vector3::z());
            UnitQuaternion::from_axis_angle(&axis, std::f64::consts::PI - delta)
        }
    };
    let v_cam = stars_in_field(&mut rng, n, fov_deg * DEG);
    let v_icrs = v_cam.iter().map(|b| truth.inverse() * b).collect();
    Scene { truth, v_icrs, v_cam }
}

/// 512 cases unless `PROPTEST_CASES` says otherwise; no regression files (failures print their seed).
fn config() -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES").ok().and_then(|c| c.parse().ok()).unwrap_or(512);
    ProptestConfig { cases, failure_persistence: None, ..ProptestConfig::default() }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn noise_free_recovery(seed in any::<u64>(), n in 2usize..=50, fov_deg in 5.0f64..40.0,
                           half_turn in prop::option::weighted(0.3, 0.0f64..1e-3)) {
        let s = scene(seed, n, fov_deg, half_turn);
        let sigma = vec![ARCSEC; n];
        let sol = quest(&s.v_cam, &s.v_icrs, &sigma).unwrap();
        let err = sol.cam_from_icrs.angle_to(&s.truth);
        prop_assert!(err < 1e-9, "error {err:e} rad");
        prop_assert!(sol.cam_from_icrs.w >= 0.0);
        prop_assert!(sol.residuals_rad.iter().all(|&r| r < 1e-9));
        let oracle = svd_attitude(&s.v_cam, &s.v_icrs, &sigma).unwrap();
        prop_assert!(oracle.cam_from_icrs.angle_to(&s.truth) < 1e-9);
    }

    #[test]
    fn quest_equals_svd_on_noisy_inputs(seed in any::<u64>(), n in 2usize..=50, fov_deg in 5.0f64..40.0,
                                        half_turn in prop::option::weighted(0.2, 0.0f64..1e-3)) {
        let s = scene(seed, n, fov_deg, half_turn);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
        let sigma: Vec<f64> = (0..n).map(|_| rng.random_range(0.5..20.0) * ARCSEC).collect();
        let v_cam: Vec<_> = s.v_cam.iter().zip(&sigma).map(|(b, &sg)| perturb(&mut rng, b, sg)).collect();
        let q = quest(&v_cam, &s.v_icrs, &sigma).unwrap();
        let o = svd_attitude(&v_cam, &s.v_icrs, &sigma).unwrap();
        let d = q.cam_from_icrs.angle_to(&o.cam_from_icrs);
        prop_assert!(d < 1e-10, "QUEST - SVD = {d:e} rad");
        prop_assert!((q.loss - o.loss).abs() <= 1e-6 * (1.0 + o.loss));
        prop_assert!((q.lambda_max - o.lambda_max).abs() < 1e-12);
        prop_assert_eq!(q.covariance_cam_rad2, o.covariance_cam_rad2);
        let e = quest_estimate(&v_cam, &s.v_icrs, &sigma).unwrap();
        prop_assert_eq!(e.cam_from_icrs, q.cam_from_icrs);
    }

    #[test]
    fn arbitrary_inputs_never_panic(raw in prop::collection::vec(
            (prop::array::uniform3(prop_oneof![-2.0f64..2.0, Just(0.0), Just(f64::NAN), Just(f64::INFINITY)]),
             prop::array::uniform3(prop_oneof![-2.0f64..2.0, Just(0.0), Just(f64::NAN)]),
             prop_oneof![1e-7f64..1e-2, Just(0.0), Just(-1.0), Just(f64::NAN)]), 0..6)) {
        let v_cam: Vec<_> = raw.iter().map(|(a, _, _)| Vector3::from(*a)).collect();
        let v_icrs: Vec<_> = raw.iter().map(|(_, b, _)| Vector3::from(*b)).collect();
        let sigma: Vec<_> = raw.iter().map(|(_, _, s)| *s).collect();
        for sol in [quest(&v_cam, &v_icrs, &sigma), svd_attitude(&v_cam, &v_icrs, &sigma)].into_iter().flatten() {
            prop_assert!((sol.cam_from_icrs.norm() - 1.0).abs() < 1e-12);
            prop_assert!(sol.cam_from_icrs.w >= 0.0);
            prop_assert!(sol.covariance_cam_rad2.iter().all(|x| x.is_finite()));
            prop_assert!(sol.covariance_cam_rad2.diagonal().iter().all(|&x| x > 0.0));
        }
    }
}

/// Monte Carlo of the covariance: returns (predicted diagonal, measured diagonal, measured correlations vs
/// predicted, mean 2*loss) over `trials` noisy realisations of one geometry.
fn monte_carlo(seed: u64, n: usize, fov_deg: f64, sigma_range_arcsec: (f64, f64), trials: usize) -> MonteCarlo {
    let s = scene(seed, n, fov_deg, None);
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(1));
    let sigma: Vec<f64> =
        (0..n).map(|_| rng.random_range(sigma_range_arcsec.0..=sigma_range_arcsec.1) * ARCSEC).collect();
    let predicted = quest(&s.v_cam, &s.v_icrs, &sigma).unwrap().covariance_cam_rad2;
    let mut sum = Vector3::zeros();
    let mut sum_sq = Matrix3::zeros();
    let mut two_loss = 0.0;
    for _ in 0..trials {
        let v_cam: Vec<_> = s.v_cam.iter().zip(&sigma).map(|(b, &sg)| perturb(&mut rng, b, sg)).collect();
        let sol = quest(&v_cam, &s.v_icrs, &sigma).unwrap();
        // R_hat = Exp(dtheta) R_true: dtheta in the camera frame.
        let dtheta = (sol.cam_from_icrs * s.truth.inverse()).scaled_axis();
        sum += dtheta;
        sum_sq += dtheta * dtheta.transpose();
        two_loss += 2.0 * sol.loss;
    }
    let t = trials as f64;
    let mean = sum / t;
    let measured = (sum_sq - t * mean * mean.transpose()) / (t - 1.0);
    MonteCarlo { predicted, measured, mean, mean_two_loss: two_loss / t, dof: 2 * n - 3 }
}

struct MonteCarlo {
    predicted: Matrix3<f64>,
    measured: Matrix3<f64>,
    mean: Vector3<f64>,
    mean_two_loss: f64,
    dof: usize,
}

fn check_monte_carlo(name: &str, mc: &MonteCarlo, trials: usize) {
    let axes = ["x (cross-boresight)", "y (cross-boresight)", "z (roll)"];
    println!("{name}: {trials} trials");
    for (k, axis) in axes.iter().enumerate() {
        let (p, m) = (mc.predicted[(k, k)].sqrt(), mc.measured[(k, k)].sqrt());
        let ratio = mc.measured[(k, k)] / mc.predicted[(k, k)];
        println!(
            "  {axis}: predicted sigma {:.4} arcsec, measured {:.4} arcsec, variance ratio {ratio:.4}",
            p / ARCSEC,
            m / ARCSEC
        );
        assert!((ratio - 1.0).abs() < 0.10, "{name} axis {axis}: variance ratio {ratio}");
        // Unbiased: the mean error is within 4 standard errors of zero.
        assert!(mc.mean[k].abs() < 4.0 * p / (trials as f64).sqrt(), "{name} axis {axis}: mean {}", mc.mean[k]);
    }
    for (i, j) in [(0, 1), (0, 2), (1, 2)] {
        let norm = (mc.predicted[(i, i)] * mc.predicted[(j, j)]).sqrt();
        let (pc, mcorr) = (mc.predicted[(i, j)] / norm, mc.measured[(i, j)] / norm);
        println!("  correlation ({i},{j}): predicted {pc:+.4}, measured {mcorr:+.4}");
        assert!((pc - mcorr).abs() < 0.1, "{name} correlation ({i},{j})");
    }
    println!("  mean 2*loss {:.3} (chi-square dof {})", mc.mean_two_loss, mc.dof);
    assert!((mc.mean_two_loss / mc.dof as f64 - 1.0).abs() < 0.05);
}

#[test]
fn covariance_matches_monte_carlo_wide_field() {
    let trials = 5000;
    let mc = monte_carlo(20270101, 20, 10.0, (1.0, 3.0), trials);
    check_monte_carlo("20 stars, 10 deg field, sigma 1-3 arcsec", &mc, trials);
}

#[test]
fn covariance_matches_monte_carlo_few_stars_narrow_field() {
    let trials = 5000;
    let mc = monte_carlo(7, 4, 5.0, (5.0, 5.0), trials);
    check_monte_carlo("4 stars, 5 deg field, sigma 5 arcsec", &mc, trials);
    // Roll is the weak axis on a narrow field.
    assert!(mc.predicted[(2, 2)] > 10.0 * mc.predicted[(0, 0)]);
}

/// Not a check: prints the worst noise-free error and the worst QUEST - SVD difference over many random scenes
/// (`cargo test -p startrack --test attitude_props worst_case -- --ignored --nocapture`).
#[test]
#[ignore]
fn worst_case_report() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let (mut worst_free, mut worst_diff) = (0.0f64, 0.0f64);
    for trial in 0..100_000u64 {
        let n = rng.random_range(2..=50);
        let fov = rng.random_range(5.0..40.0);
        let half = (trial % 4 == 0).then(|| rng.random_range(0.0..1e-3));
        let s = scene(trial, n, fov, half);
        let sigma: Vec<f64> = (0..n).map(|_| rng.random_range(0.5..20.0) * ARCSEC).collect();
        let q = quest(&s.v_cam, &s.v_icrs, &sigma).unwrap();
        worst_free = worst_free.max(q.cam_from_icrs.angle_to(&s.truth));
        let v_cam: Vec<_> = s.v_cam.iter().zip(&sigma).map(|(b, &sg)| perturb(&mut rng, b, sg)).collect();
        let q = quest(&v_cam, &s.v_icrs, &sigma).unwrap();
        let o = svd_attitude(&v_cam, &s.v_icrs, &sigma).unwrap();
        worst_diff = worst_diff.max(q.cam_from_icrs.angle_to(&o.cam_from_icrs));
    }
    println!(
        "100000 scenes: worst noise-free QUEST error {worst_free:.3e} rad, worst |QUEST - SVD| {worst_diff:.3e} rad"
    );
}
