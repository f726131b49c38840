//! Identification tests on synthetic centroid sets projected from the shipped catalog (`field.rs`), with noise,
//! false stars, missing stars and magnitude errors; bad inputs; the index file format.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod common_identify;

use common_identify::*;
use nalgebra::Vector3;
use proptest::prelude::*;
use rand::RngExt;
use rand::seq::SliceRandom;
use startrack::Error;
use startrack::identify::{
    BoresightCone, IndexParams, Optics, PatternIndex, Solution, SolveOutcome, SolveParams, Solver, ln_poisson_tail,
};
use startrack::units::{ARCSEC, DEG, angle_between};

fn boresight_error(s: &Solution, fr: &Frame) -> f64 {
    angle_between(&(s.cam_from_icrs.inverse() * Vector3::z()), &(fr.truth.inverse() * Vector3::z()))
}

fn fov_optics(fr: &Frame, estimate_deg: Option<f64>, err_deg: f64) -> Optics<'static> {
    Optics::Fov {
        width_px: 1024,
        height_px: 768,
        fov_estimate_rad: estimate_deg.map_or(fr.fov_rad, |d| d * DEG),
        fov_max_error_rad: err_deg * DEG,
    }
}

fn solve(fr: &Frame, optics: Optics<'_>) -> SolveOutcome {
    Solver::new().solve(catalog(), index(), &fr.xy, None, optics, &SolveParams::default(), &mut |_| false).unwrap()
}

/// Checks a solution against the truth: boresight within 0.1 deg is "right"; every matched HIP is the true one.
fn check(s: &Solution, fr: &Frame) -> bool {
    let right = boresight_error(s, fr) < 0.1 * DEG;
    if right {
        // Every identity is the true one, except between the members of a pair closer than 3 px (the generator
        // gives each its own centroid; either assignment is right) and a false star that fell on a catalog star
        // fainter than those detected.
        let pixel_rad = s.fov_x_rad / 1024.0;
        for m in &s.matches {
            let truth = fr.hip[m.centroid_index];
            if m.hip != truth && truth != 0 {
                let a = catalog().v_icrs()[catalog().find_hip(truth).unwrap()];
                let b = catalog().v_icrs()[m.catalog_index];
                assert!(
                    angle_between(&a, &b) < 3.0 * pixel_rad,
                    "centroid {} (HIP {truth}) matched to HIP {}",
                    m.centroid_index,
                    m.hip
                );
            }
        }
    }
    right
}

/// CI-sized success rate: 200 random attitudes, FOV 10-20 deg, 1024x768, noise 0.1-0.3 px, 2 false stars among
/// the 30 brightest: all solved, none wrong; boresight error consistent with the QUEST covariance.
#[test]
fn success_rate_two_false_stars() {
    let mut r = rng(11);
    let mut chi2 = Vec::new();
    for t in 0..200 {
        let fr = frame(&mut r, (10.0, 20.0), 2, 30, 0.0);
        match solve(&fr, fov_optics(&fr, None, 0.0)) {
            SolveOutcome::Solved(s) => {
                assert!(check(&s, &fr), "trial {t}: wrong attitude, error {} deg", boresight_error(&s, &fr) / DEG);
                assert!(s.false_match_probability < 1e-9);
                assert!(s.matches.len() >= 10);
                // The FOV is estimated to better than 0.1 %.
                assert!((s.fov_x_rad / fr.fov_rad - 1.0).abs() < 1e-3, "trial {t}: fov {}", s.fov_x_rad / DEG);
                // Error of the x/y axes against the covariance (truth error rotation in the camera frame).
                let d = (s.cam_from_icrs * fr.truth.inverse()).scaled_axis();
                let p = s.covariance_cam_rad2;
                chi2.push(d.x * d.x / p[(0, 0)] + d.y * d.y / p[(1, 1)]);
            }
            other => panic!("trial {t}: {other:?}"),
        }
    }
    // No sigmas given: the covariance is rescaled by the fit's scatter (covariance_follows_the_scatter_...), so
    // chi2 with 2 dof has its median near 1.39.
    chi2.sort_by(f64::total_cmp);
    let median = chi2[chi2.len() / 2];
    assert!(median < 2.0, "median chi2 (2 dof) {median}");
}

/// Ten false stars among the 30: at least 98 % solved, none wrong.
#[test]
fn success_rate_ten_false_stars() {
    let mut r = rng(12);
    let mut solved = 0;
    for t in 0..100 {
        let fr = frame(&mut r, (10.0, 20.0), 10, 30, 0.0);
        if let SolveOutcome::Solved(s) = solve(&fr, fov_optics(&fr, None, 0.0)) {
            assert!(check(&s, &fr), "trial {t}: wrong attitude");
            solved += 1;
        }
    }
    assert!(solved >= 98, "{solved} of 100 solved");
}

/// A calibrated camera, magnitude errors of 0.3 mag, 3 false stars: all solved with the camera's focal length.
#[test]
fn known_camera_and_magnitude_errors() {
    let mut r = rng(13);
    for t in 0..60 {
        let fr = frame(&mut r, (10.0, 20.0), 3, 30, 0.3);
        match solve(&fr, Optics::Camera(&fr.camera)) {
            SolveOutcome::Solved(s) => {
                assert!(check(&s, &fr), "trial {t}");
                assert!(!s.focal_length_estimated);
                assert_eq!(s.focal_length_px, fr.camera.params().focal_length_px);
            }
            other => panic!("trial {t}: {other:?}"),
        }
    }
}

/// Unknown focal length: the FOV is only known to be 15 +- 5.5 deg; it is estimated to 0.1 %.
#[test]
fn unknown_focal_length_in_a_range() {
    let mut r = rng(14);
    for t in 0..60 {
        let fr = frame(&mut r, (10.0, 20.0), 2, 30, 0.0);
        match solve(&fr, fov_optics(&fr, Some(15.0), 5.5)) {
            SolveOutcome::Solved(s) => {
                assert!(check(&s, &fr), "trial {t}");
                assert!(s.focal_length_estimated);
                assert!((s.fov_x_rad / fr.fov_rad - 1.0).abs() < 1e-3, "trial {t}: fov {}", s.fov_x_rad / DEG);
            }
            other => panic!("trial {t}: {other:?}"),
        }
    }
}

/// Missing stars: only every other of the 40 brightest is detected (plus two false): still solved, right.
#[test]
fn missing_stars() {
    let mut r = rng(15);
    for t in 0..40 {
        let mut fr = frame(&mut r, (12.0, 20.0), 0, 40, 0.0);
        let keep: Vec<usize> = (0..fr.xy.len()).filter(|i| i % 2 == 1 || *i < 2).collect();
        fr.xy = keep.iter().map(|&i| fr.xy[i]).collect();
        fr.hip = keep.iter().map(|&i| fr.hip[i]).collect();
        if let SolveOutcome::Solved(s) = solve(&fr, fov_optics(&fr, None, 0.0)) {
            assert!(check(&s, &fr), "trial {t}");
        } else if fr.xy.len() >= 15 {
            panic!("trial {t}: not solved with {} stars", fr.xy.len());
        }
    }
}

/// Frames of false stars only never give a solution.
#[test]
fn random_points_never_solve() {
    let mut r = rng(16);
    for t in 0..30 {
        let xy: Vec<[f64; 2]> = (0..30).map(|_| [r.random_range(0.0..1024.0), r.random_range(0.0..768.0)]).collect();
        let optics =
            Optics::Fov { width_px: 1024, height_px: 768, fov_estimate_rad: 15.0 * DEG, fov_max_error_rad: 5.0 * DEG };
        let params = SolveParams { max_candidates: 20_000, ..SolveParams::default() };
        let out = Solver::new().solve(catalog(), index(), &xy, None, optics, &params, &mut |_| false).unwrap();
        assert!(!matches!(out, SolveOutcome::Solved(_)), "trial {t}: random points solved: {out:?}");
    }
}

/// A boresight cone (sky hint) about the truth solves as blind does; one that leaves the truth out never gives an
/// attitude outside it (the true one is rejected, and no wrong one inside is accepted); bad cones are named.
#[test]
fn boresight_cone_keeps_solutions_inside() {
    let mut r = rng(19);
    for t in 0..20 {
        let fr = frame(&mut r, (12.0, 16.0), 3, 30, 0.0);
        let opt = fov_optics(&fr, None, 0.0);
        let b = fr.truth.inverse_transform_vector(&Vector3::z());
        let (ra, dec) = (b.y.atan2(b.x), b.z.asin());
        let go = |cone: Option<BoresightCone>| {
            let params = SolveParams { max_candidates: 5_000, boresight_cone: cone, ..SolveParams::default() };
            Solver::new().solve(catalog(), index(), &fr.xy, None, opt, &params, &mut |_| false).unwrap()
        };
        let blind = go(None);
        let inside = go(Some(BoresightCone::from_ra_dec(ra, dec, 2.0 * DEG).unwrap()));
        match (&blind, &inside) {
            (SolveOutcome::Solved(a), SolveOutcome::Solved(h)) => {
                assert!(boresight_error(h, &fr) < 60.0 * ARCSEC, "trial {t}");
                assert!(angle_between(&a.cam_from_icrs.inverse_transform_vector(&Vector3::z()), &b) < 0.1 * DEG);
            }
            (SolveOutcome::Solved(_), o) => panic!("trial {t}: blind solved, hinted {o:?}"),
            _ => {}
        }
        // The cone 10 deg away with a 5 deg radius holds no true attitude.
        let off = BoresightCone::from_ra_dec(ra, (dec + 10.0 * DEG).min(89.0 * DEG), 5.0 * DEG).unwrap();
        if let SolveOutcome::Solved(s) = go(Some(off)) {
            assert!(off.contains(&s.cam_from_icrs), "trial {t}: a solution outside the cone");
            panic!("trial {t}: a wrong attitude inside the cone: {:?}", s.cam_from_icrs);
        }
    }
    for (ra, dec, rad) in [(f64::NAN, 0.0, 0.1), (0.0, 2.0, 0.1), (0.0, 0.0, 0.0), (0.0, 0.0, 4.0)] {
        assert!(matches!(BoresightCone::from_ra_dec(ra, dec, rad), Err(Error::InvalidParameter { .. })));
    }
}

#[test]
fn bad_inputs() {
    let mut r = rng(17);
    let fr = frame(&mut r, (12.0, 14.0), 0, 30, 0.0);
    let mut solver = Solver::new();
    let p = SolveParams::default();
    let opt = fov_optics(&fr, None, 0.0);
    let cat = catalog();
    let idx = index();
    let mut go = |xy: &[[f64; 2]], sigma: Option<&[f64]>, optics: Optics<'_>, p: &SolveParams| {
        solver.solve(cat, idx, xy, sigma, optics, p, &mut |_| false)
    };
    // NaN centroid.
    let mut xy = fr.xy.clone();
    xy[3][1] = f64::NAN;
    assert!(matches!(go(&xy, None, opt, &p), Err(Error::InvalidParameter { field, .. }) if field == "xy_px[3]"));
    // Empty, one star, three stars.
    assert_eq!(go(&[], None, opt, &p).unwrap(), SolveOutcome::TooFewStars { got: 0 });
    assert_eq!(go(&fr.xy[..1], None, opt, &p).unwrap(), SolveOutcome::TooFewStars { got: 1 });
    assert_eq!(go(&fr.xy[..3], None, opt, &p).unwrap(), SolveOutcome::TooFewStars { got: 3 });
    // Absurd FOV, negative error, zero image.
    for (fov, err) in [(0.0, 0.0), (f64::NAN, 0.0), (170.0, 0.0), (15.0, -1.0), (15.0, 20.0)] {
        let o =
            Optics::Fov { width_px: 1024, height_px: 768, fov_estimate_rad: fov * DEG, fov_max_error_rad: err * DEG };
        assert!(matches!(go(&fr.xy, None, o, &p), Err(Error::InvalidParameter { .. })), "fov {fov} err {err}");
    }
    let o = Optics::Fov { width_px: 0, height_px: 768, fov_estimate_rad: 15.0 * DEG, fov_max_error_rad: 0.0 };
    assert!(go(&fr.xy, None, o, &p).is_err());
    // Sigma of the wrong length or not positive.
    assert!(matches!(go(&fr.xy, Some(&[0.3; 3]), opt, &p), Err(Error::Shape(_))));
    let mut s = vec![0.3; fr.xy.len()];
    s[2] = 0.0;
    assert!(go(&fr.xy, Some(&s), opt, &p).is_err());
    // Parameters out of range.
    assert!(go(&fr.xy, None, opt, &SolveParams { pattern_tolerance: 0.0, ..p }).is_err());
    assert!(go(&fr.xy, None, opt, &SolveParams { false_match_threshold: f64::NAN, ..p }).is_err());
    // Four identical centroids, all centroids duplicated: no panic, no wrong answer.
    assert!(!matches!(go(&[[100.0, 100.0]; 4], None, opt, &p).unwrap(), SolveOutcome::Solved(_)));
    let dup: Vec<[f64; 2]> = fr.xy.iter().flat_map(|&q| [q, q]).collect();
    match go(&dup, None, opt, &p).unwrap() {
        SolveOutcome::Solved(s) => assert!(boresight_error(&s, &fr) < 0.1 * DEG),
        SolveOutcome::NoMatch { .. } => {}
        other => panic!("{other:?}"),
    }
    // Budget.
    assert_eq!(
        Solver::new().solve(cat, idx, &fr.xy, None, opt, &p, &mut |_| true).unwrap(),
        SolveOutcome::Timeout { tried: 0 }
    );
}

/// Found by the `solve` fuzz target (a timeout): in FOV mode a frame far longer than its focal length (1024 x
/// 199415 px at 8 deg across the width, which `startrack solve --width-px 1024 --height-px 199415` accepts) made
/// the small-angle focal tolerance about 4, so every pattern's tolerance box spanned all 50^5 ratio-bin keys,
/// collected before any record was scanned: the first pattern never finished (its range list grew by
/// gigabytes) and neither the budget nor `should_stop` was reached. Now such a frame computes the ratios at
/// both ends of the focal range, and any box over too many keys scans the records once: every solve below ends
/// within its budget, without a wrong answer.
#[test]
fn elongated_frames_and_wide_tolerance_boxes_end_within_the_budget() {
    let mut r = rng(19);
    let fr = frame(&mut r, (12.0, 14.0), 0, 30, 0.0);
    let cases = [
        (8.06, 0.0, 0.005, 199_415), // the fuzzer's input
        (13.0, 0.0, 0.1, 199_415),
        (30.0, 29.5, 0.1, 768), // a focal range of a factor of 60 and the widest pattern tolerance
        (30.0, 29.5, 0.1, 1_000_000),
    ];
    for (fov_deg, err_deg, tol, height_px) in cases {
        let optics = Optics::Fov {
            width_px: 1024,
            height_px,
            fov_estimate_rad: fov_deg * DEG,
            fov_max_error_rad: err_deg * DEG,
        };
        let params = SolveParams { pattern_tolerance: tol, max_candidates: 3000, ..SolveParams::default() };
        let mut patterns = 0usize;
        let out = Solver::new()
            .solve(catalog(), index(), &fr.xy, None, optics, &params, &mut |_| {
                patterns += 1;
                patterns > 20_000
            })
            .unwrap();
        match out {
            SolveOutcome::Solved(s) => assert!(boresight_error(&s, &fr) < 0.1 * DEG, "fov {fov_deg}: wrong"),
            SolveOutcome::NoMatch { .. } | SolveOutcome::Timeout { .. } => {}
            other => panic!("fov {fov_deg} height {height_px}: {other:?}"),
        }
    }
}

#[test]
fn sigma_weights_are_used() {
    let mut r = rng(18);
    let fr = frame(&mut r, (12.0, 14.0), 0, 30, 0.0);
    let covariance_xx = |sigma_px: f64| {
        let sigma = vec![sigma_px; fr.xy.len()];
        let out = Solver::new()
            .solve(
                catalog(),
                index(),
                &fr.xy,
                Some(&sigma),
                fov_optics(&fr, None, 0.0),
                &SolveParams::default(),
                &mut |_| false,
            )
            .unwrap();
        let SolveOutcome::Solved(s) = out else { panic!("{out:?}") };
        s.covariance_cam_rad2[(0, 0)]
    };
    // Given sigmas are used: the covariance scales with sigma^2 (0.2 vs 0.5 px on centroids scattered by 0.1-0.3 px:
    // the fit's residuals only ever inflate measured sigmas, and neither needs it here).
    let ratio = covariance_xx(0.2) / covariance_xx(0.5);
    assert!((ratio - 0.16).abs() < 0.02, "{ratio}");
}

/// Without per-star sigmas the solver's default (0.5 px) is only a placeholder, and the covariance is rescaled by
/// the fit's reduced chi-square: over 300 random frames (noise 0.1-0.3 px, 2 false stars) the attitude error
/// over the reported sigma has an RMS within 20 % of 1 about each axis. (With the sigmas given, only inflation
/// applies: `sigma_weights_are_used`.)
#[test]
fn covariance_follows_the_scatter_without_sigmas() {
    let mut r = rng(19);
    let mut ss = [0.0; 3];
    let mut n = 0usize;
    for t in 0..300 {
        let fr = frame(&mut r, (10.0, 20.0), 2, 30, 0.0);
        let SolveOutcome::Solved(s) = solve(&fr, fov_optics(&fr, None, 0.0)) else { continue };
        assert!(check(&s, &fr), "trial {t}");
        let d = (s.cam_from_icrs * fr.truth.inverse()).scaled_axis();
        for (k, acc) in ss.iter_mut().enumerate() {
            *acc += d[k] * d[k] / s.covariance_cam_rad2[(k, k)];
        }
        n += 1;
    }
    assert!(n >= 295, "only {n} of 300 solved");
    let rms = ss.map(|v| (v / n as f64).sqrt());
    eprintln!("attitude error / sigma RMS (x, y, roll) over {n} frames: {rms:.3?}");
    assert!(rms.iter().all(|r| (0.8..1.2).contains(r)), "{rms:?}");
}

#[test]
fn poisson_tail_values() {
    assert_eq!(ln_poisson_tail(0.3, 0), 0.0);
    assert_eq!(ln_poisson_tail(0.0, 2), f64::NEG_INFINITY);
    // P(X >= 1) = 1 - e^-lambda; P(X >= 2) = 1 - e^-l (1 + l).
    let l: f64 = 0.05;
    assert!((ln_poisson_tail(l, 1).exp() / (1.0 - (-l).exp()) - 1.0).abs() < 1e-12);
    assert!((ln_poisson_tail(l, 2).exp() / (1.0 - (-l).exp() * (1.0 + l)) - 1.0).abs() < 1e-9);
    // Deep tails in logs, against the direct sum of terms: lambda 1e-3, k 12.
    let direct: f64 =
        (12..40).map(|k| (-1e-3f64).exp() * 1e-3f64.powi(k) / (1..=k).map(f64::from).product::<f64>()).sum();
    assert!((ln_poisson_tail(1e-3, 12) - direct.ln()).abs() < 1e-9);
    // Never above 1, also when lambda exceeds k.
    assert!(ln_poisson_tail(30.0, 3) <= 0.0 && ln_poisson_tail(30.0, 3) > -1e-9);
}

#[test]
fn index_file_round_trip_and_corruption() {
    let idx = index();
    assert!(idx.file_size() <= 20_000_000, "{} bytes", idx.file_size());
    let bytes = idx.to_bytes();
    assert_eq!(bytes.len(), idx.file_size());
    let back = PatternIndex::from_bytes(&bytes, catalog()).unwrap();
    assert_eq!(back.records(), idx.records());
    assert_eq!(back.pattern_stars(), idx.pattern_stars());
    assert_eq!(back.params(), idx.params());
    assert_eq!(back.scales_rad(), idx.scales_rad());
    let reason = |b: &[u8]| match PatternIndex::from_bytes(b, catalog()) {
        Err(Error::CatalogFile { reason, .. }) => reason,
        other => panic!("expected a file error, got {:?}", other.map(|i| i.len())),
    };
    assert!(reason(&bytes[..bytes.len() - 1]).contains("truncated"));
    assert!(reason(&bytes[..5]).contains("truncated"));
    assert!(reason(&bytes[..100]).contains("truncated"));
    assert!(reason(&[]).contains("truncated"));
    let mut b = bytes.clone();
    b.push(0);
    assert!(reason(&b).contains("trailing"));
    let mut b = bytes.clone();
    b[0] = b'X';
    assert!(reason(&b).contains("magic"));
    let mut b = bytes.clone();
    b[8] = 99;
    assert!(reason(&b).contains("version"));
    let mut b = bytes.clone();
    let n = b.len();
    b[n - 30] ^= 0x40;
    assert!(reason(&b).contains("checksum"));
    let mut b = bytes.clone();
    b[16] ^= 1; // catalog checksum
    assert!(reason(&b).contains("another catalog"));
    let mut b = bytes.clone();
    b[68..72].copy_from_slice(&0u32.to_le_bytes()); // ratio_bins
    assert!(reason(&b).contains("ratio_bins"));
    // Files too.
    let dir = std::env::temp_dir().join(format!("startrack-idx-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("i.stidx");
    idx.save(&path).unwrap();
    assert_eq!(PatternIndex::open(&path, catalog()).unwrap().len(), idx.len());
    assert!(matches!(PatternIndex::open(dir.join("none"), catalog()), Err(Error::CatalogFile { .. })));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn index_params_are_checked_and_scales_cover_the_range() {
    let p = IndexParams::for_fov_range(10.0 * DEG, 30.0 * DEG);
    let s = p.scales_rad();
    assert_eq!(s.len(), 3);
    assert!((s[2] / DEG - 22.5).abs() < 1e-9);
    for bad in [
        IndexParams { fov_min_rad: 1.0 * DEG, ..p },
        IndexParams { fov_max_rad: 5.0 * DEG, ..p },
        IndexParams { scale_ratio: 1.0, ..p },
        IndexParams { stars_per_field: 3, ..p },
        IndexParams { ratio_bins: 2, ..p },
        IndexParams { density_cap: 2, ..p },
        IndexParams { mag_limit_v: f64::NAN, ..p },
    ] {
        assert!(PatternIndex::build(catalog(), &bad).is_err(), "{bad:?}");
    }
    // A 5-40 deg range builds (wide ranges are supported).
    let wide = IndexParams { stars_per_field: 6, ..IndexParams::for_fov_range(5.0 * DEG, 40.0 * DEG) };
    let w = PatternIndex::build(catalog(), &wide).unwrap();
    assert!(w.scales_rad().len() >= 5 && w.len() > 100_000);
}

/// Pattern stars cover the sky evenly: every lattice disc of the smallest scale holds at least 4 of them.
#[test]
fn pattern_stars_cover_the_sky() {
    let idx = index();
    let v = idx.pattern_star_v();
    let sky = startrack::sky_index::SkyIndex::new(v).unwrap();
    let rho = idx.params().pattern_fraction * idx.scales_rad()[0] / 2.0;
    let mut out = Vec::new();
    let mut r = rng(19);
    for _ in 0..2000 {
        let c = random_attitude(&mut r) * Vector3::z();
        out.clear();
        sky.stars_in_cone(&c, rho, &mut out).unwrap();
        assert!(out.len() >= 4, "only {} pattern stars within {} deg of {c:?}", out.len(), rho / DEG);
    }
}

proptest! {
    // With random cases this property found a real false match (frame seed 5047: a wrong attitude, 0.54 deg
    // off, accepted with 10 matches at P_false = 7e-10 < 1e-9 on the 3rd candidate), fixed by the Bonferroni
    // acceptance (P_false x candidates tried; docs/identify.md, "Known false match"). Seed 5047 stays in every
    // run; the other cases come from a fixed seed so that CI is deterministic.
    #![proptest_config(ProptestConfig {
        cases: 24,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20261213), failure_persistence: None,
        ..ProptestConfig::default()
    })]
    /// Identification does not depend on the order of the centroids (beyond which patterns come first): a
    /// shuffled frame gives the same attitude and the same identities.
    #[test]
    fn order_invariance(seed in prop_oneof![Just(5047u64), 0u64..10_000u64]) {
        let mut r = rng(seed);
        let fr = frame(&mut r, (10.0, 20.0), 2, 30, 0.0);
        let mut perm: Vec<usize> = (0..fr.xy.len()).collect();
        perm.shuffle(&mut r);
        let xy: Vec<[f64; 2]> = perm.iter().map(|&i| fr.xy[i]).collect();
        let a = solve(&fr, fov_optics(&fr, None, 0.0));
        let b = Solver::new().solve(catalog(), index(), &xy, None, fov_optics(&fr, None, 0.0), &SolveParams::default(), &mut |_| false).unwrap();
        let (SolveOutcome::Solved(a), SolveOutcome::Solved(b)) = (a, b) else { panic!("not both solved") };
        // The same attitude to within 3 sigma of its reported error (the match sets may differ by a star at the edge of
        // the match radius), and no centroid identified differently.
        let bore = |q: &nalgebra::UnitQuaternion<f64>| q.inverse() * Vector3::z();
        let sigma = a.covariance_cam_rad2[(0, 0)].max(a.covariance_cam_rad2[(1, 1)]).sqrt();
        let d_rad = angle_between(&bore(&a.cam_from_icrs), &bore(&b.cam_from_icrs));
        let ea = angle_between(&bore(&a.cam_from_icrs), &bore(&fr.truth)) / ARCSEC;
        let eb = angle_between(&bore(&b.cam_from_icrs), &bore(&fr.truth)) / ARCSEC;
        prop_assert!(d_rad < 3.0 * sigma.max(0.5 * ARCSEC), "boresights {:.2} arcsec apart, sigma {:.2} arcsec, {} vs {} matches, errors vs truth {:.1} / {:.1} arcsec, fov a {:.3} b {:.3} true {:.3} deg, pfalse {:e} {:e} tried {} {}", d_rad / ARCSEC, sigma / ARCSEC, a.matches.len(), b.matches.len(), ea, eb, a.fov_x_rad / DEG, b.fov_x_rad / DEG, fr.fov_rad / DEG, a.false_match_probability, b.false_match_probability, a.candidates_tried, b.candidates_tried);
        let ida: std::collections::BTreeMap<usize, u32> = a.matches.iter().map(|m| (m.centroid_index, m.hip)).collect();
        let idb: std::collections::BTreeMap<usize, u32> = b.matches.iter().map(|m| (perm[m.centroid_index], m.hip)).collect();
        let mut differ = 0;
        for (c, h) in &ida {
            match idb.get(c) {
                Some(h2) => prop_assert_eq!(h, h2),
                None => differ += 1,
            }
        }
        differ += idb.keys().filter(|c| !ida.contains_key(c)).count();
        prop_assert!(differ <= 2, "match sets differ by {}", differ);
    }
}

/// FOV mode on a lens with visible barrel distortion (20 deg across, k1 = -0.3: 7 px at the corners): the
/// refinement fits k1, and the FOV (angle between the edge midpoints' rays), the focal length and the boresight
/// come out as the truth's. A pinhole frame keeps k1 = 0 (the fit does not halve its residuals).
#[test]
fn radial_distortion_is_fitted_in_fov_mode() {
    use rand_distr::{Distribution, Normal};
    use startrack::camera::{BrownConrady, Camera, CameraParams, focal_length_px_from_fov};
    use startrack::field::stars_in_field;
    let mut r = rng(77);
    let noise = Normal::new(0.0, 0.2).unwrap();
    let f = focal_length_px_from_fov(20.0 * DEG, 1024.0).unwrap();
    let cam = Camera::new(CameraParams {
        distortion: BrownConrady { k1: -0.3, ..Default::default() },
        ..CameraParams::pinhole(1024, 768, f)
    })
    .unwrap();
    let mut fitted = 0;
    for t in 0..10 {
        let truth = random_attitude(&mut r);
        let stars = stars_in_field(catalog(), &cam, &truth, None).unwrap();
        let xy: Vec<[f64; 2]> = stars
            .iter()
            .take(60)
            .map(|s| [s.pixel[0] + noise.sample(&mut r), s.pixel[1] + noise.sample(&mut r)])
            .collect();
        let optics =
            Optics::Fov { width_px: 1024, height_px: 768, fov_estimate_rad: 20.0 * DEG, fov_max_error_rad: 1.0 * DEG };
        let out = Solver::new()
            .solve(catalog(), index(), &xy, None, optics, &SolveParams::default(), &mut |_| false)
            .unwrap();
        let SolveOutcome::Solved(s) = out else { panic!("trial {t}: {out:?}") };
        let bore = angle_between(&(s.cam_from_icrs.inverse() * Vector3::z()), &(truth.inverse() * Vector3::z()));
        assert!(bore < 10.0 * ARCSEC, "trial {t}: boresight {} arcsec", bore / ARCSEC);
        if s.matches.len() >= 15 {
            fitted += 1;
            assert!((s.distortion_k1 + 0.3).abs() < 0.03, "trial {t}: k1 {}", s.distortion_k1);
            assert!((s.fov_x_rad / cam.fov_x_rad() - 1.0).abs() < 5e-4, "trial {t}: fov {}", s.fov_x_rad / DEG);
            assert!((s.focal_length_px / f - 1.0).abs() < 1e-3, "trial {t}: f {}", s.focal_length_px);
            // The reported sigmas cover the errors (and k1's is not zero: it was fitted).
            let sg = s.optics_sigma;
            assert!(sg.distortion_k1 > 0.0, "trial {t}: {sg:?}");
            assert!(
                (s.distortion_k1 + 0.3).abs() < 5.0 * sg.distortion_k1,
                "trial {t}: k1 {} +- {}",
                s.distortion_k1,
                sg.distortion_k1
            );
            assert!((s.fov_x_rad - cam.fov_x_rad()).abs() < 5.0 * sg.fov_x_rad, "trial {t}: fov {:?}", sg);
        }
    }
    assert!(fitted >= 8, "only {fitted} of 10 trials had 15 matches");
    let mut r = rng(78);
    for _ in 0..20 {
        let fr = frame(&mut r, (10.0, 20.0), 2, 30, 0.0);
        if let SolveOutcome::Solved(s) = solve(&fr, fov_optics(&fr, None, 0.0)) {
            assert_eq!(s.distortion_k1, 0.0);
        }
    }
}

/// The reported 1-sigma of the estimated FOV and focal length is the scatter of the estimates: over 300 random
/// pinhole frames (FOV 10-20 deg, centroid noise 0.1-0.3 px, 2 false stars) the RMS of (FOV error / sigma) is
/// within 20 % of 1, and no error exceeds 5 sigma; with a known camera nothing is estimated and every sigma is 0.
#[test]
fn fov_sigma_matches_the_scatter() {
    let mut r = rng(91);
    let (mut sum_zx, mut sum_zy, mut sum_zf, mut n) = (0.0, 0.0, 0.0, 0usize);
    for t in 0..300 {
        let fr = frame(&mut r, (10.0, 20.0), 2, 30, 0.0);
        let SolveOutcome::Solved(s) = solve(&fr, fov_optics(&fr, Some(15.0), 5.5)) else {
            continue;
        };
        assert!(check(&s, &fr), "trial {t}");
        let sg = s.optics_sigma;
        assert!(sg.fov_x_rad > 0.0 && sg.fov_y_rad > 0.0 && sg.focal_length_px > 0.0, "trial {t}: {sg:?}");
        let f_true = fr.camera.params().focal_length_px;
        let zx = (s.fov_x_rad - fr.fov_rad) / sg.fov_x_rad;
        let zy = (s.fov_y_rad - fr.camera.fov_y_rad()) / sg.fov_y_rad;
        let zf = (s.focal_length_px - f_true) / sg.focal_length_px;
        assert!(zx.abs() < 5.0 && zf.abs() < 5.0, "trial {t}: FOV error {zx:.2} sigma, focal length {zf:.2} sigma");
        sum_zx += zx * zx;
        sum_zy += zy * zy;
        sum_zf += zf * zf;
        n += 1;
    }
    assert!(n >= 295, "only {n} of 300 solved");
    for (what, ss) in [("fov_x", sum_zx), ("fov_y", sum_zy), ("focal length", sum_zf)] {
        let rms = (ss / n as f64).sqrt();
        eprintln!("{what}: RMS of error / sigma {rms:.3} over {n} frames");
        assert!((0.8..1.2).contains(&rms), "{what}: RMS of error / sigma {rms:.3}");
    }
    let fr = frame(&mut rng(92), (12.0, 12.0 + 1e-9), 0, 30, 0.0);
    let out = Solver::new()
        .solve(catalog(), index(), &fr.xy, None, Optics::Camera(&fr.camera), &SolveParams::default(), &mut |_| false)
        .unwrap();
    let SolveOutcome::Solved(s) = out else { panic!("{out:?}") };
    assert_eq!(s.optics_sigma, startrack::identify::OpticsSigma::default());
}

/// Pixel values for the image-solver fuzz: noise, stars-like spikes, and the values that break naive code.
fn pixel_value() -> impl Strategy<Value = f32> {
    prop_oneof![
        6 => 0.0f32..200.0,
        1 => 1e3f32..6e4,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => Just(f32::MAX),
        1 => Just(-1e30f32),
        1 => Just(0.0f32),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 64,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20261213), failure_persistence: None,
        ..ProptestConfig::default()
    })]
    /// The image solver takes any frame (sizes 1-48 px a side, NaN, infinities, huge and negative values) without
    /// a panic or a hang: an outcome (unusable, too few stars, no match) or a typed error, never a solution on
    /// such noise, and its centroids and sigmas are finite.
    #[test]
    fn image_solver_takes_any_frame(
        (w, h, px) in (1usize..48, 1usize..48).prop_flat_map(|(w, h)| (Just(w), Just(h), proptest::collection::vec(pixel_value(), w * h))),
        as_u16 in any::<bool>(),
    ) {
        use startrack::detect::image::{AnyFrame, Frame as ImageFrame};
        use startrack::identify::{ImageSolveConfig, ImageSolver};
        let mut solver = ImageSolver::new(ImageSolveConfig::default()).unwrap();
        let optics = Optics::Fov {
            width_px: w as u32,
            height_px: h as u32,
            fov_estimate_rad: 20.0 * DEG,
            fov_max_error_rad: 10.0 * DEG,
        };
        let params = SolveParams { max_candidates: 2000, ..SolveParams::default() };
        let u16s: Vec<u16> = px.iter().map(|v| if v.is_finite() { v.clamp(0.0, 65535.0) as u16 } else { 65535 }).collect();
        let frame = if as_u16 {
            AnyFrame::U16(ImageFrame::contiguous(&u16s, w, h).unwrap())
        } else {
            AnyFrame::F32(ImageFrame::contiguous(&px, w, h).unwrap())
        };
        match solver.solve(&frame, catalog(), index(), optics, &params, &mut |_| false, None) {
            Ok(out) => {
                prop_assert!(!matches!(out.outcome, Some(SolveOutcome::Solved(_))), "solved noise: {out:?}");
                let (xy, sigma) = solver.centroids();
                prop_assert!(xy.iter().all(|p| p[0].is_finite() && p[1].is_finite()));
                prop_assert!(sigma.iter().all(|s| s.is_finite() && *s > 0.0));
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }
}
