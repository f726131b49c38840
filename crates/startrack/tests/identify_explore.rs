//! Exploration and profiling helpers for identification (all `#[ignore]`: run with `--ignored --nocapture`).
#![allow(clippy::unwrap_used, clippy::panic)]
mod common_identify;
use common_identify::*;
use nalgebra::Vector3;
use startrack::identify::{Optics, SolveOutcome, SolveParams, Solver};
use startrack::units::{ARCSEC, DEG, angle_between};

#[test]
#[ignore]
fn explore() {
    let t0 = std::time::Instant::now();
    let idx = index();
    eprintln!(
        "index: {} patterns, {} pattern stars, {} buckets, {:.1} MB, {:?}",
        idx.len(),
        idx.pattern_stars().len(),
        idx.n_buckets(),
        idx.file_size() as f64 / 1e6,
        t0.elapsed()
    );
    let nfalse: usize = std::env::var("NFALSE").ok().and_then(|s| s.parse().ok()).unwrap_or(2);
    let ntr: usize = std::env::var("NTR").ok().and_then(|s| s.parse().ok()).unwrap_or(200);
    let known = std::env::var("KNOWN").is_ok();
    let mut r = rng(1);
    let mut solver = Solver::new();
    let params = SolveParams::default();
    let (mut ok, mut wrong, mut fail) = (0, 0, 0);
    let mut times = vec![];
    let mut errs = vec![];
    for t in 0..ntr {
        let mag: f64 = std::env::var("MAG").ok().and_then(|s| s.parse().ok()).unwrap_or(0.0);
        let ferr: f64 = std::env::var("FERR").ok().and_then(|s| s.parse().ok()).unwrap_or(0.0);
        let fr = frame(&mut r, (10.0, 20.0), nfalse, 30, mag);
        let optics = if known {
            Optics::Camera(&fr.camera)
        } else {
            Optics::Fov {
                width_px: 1024,
                height_px: 768,
                fov_estimate_rad: if ferr > 0.0 { 15.0 * DEG } else { fr.fov_rad },
                fov_max_error_rad: ferr * DEG,
            }
        };
        let t1 = std::time::Instant::now();
        let out = solver.solve(catalog(), idx, &fr.xy, None, optics, &params, &mut |_| false).unwrap();
        times.push(t1.elapsed().as_secs_f64() * 1e3);
        match out {
            SolveOutcome::Solved(s) => {
                let b = s.cam_from_icrs.inverse() * Vector3::z();
                let bt = fr.truth.inverse() * Vector3::z();
                let e = angle_between(&b, &bt);
                if e > 0.1 * DEG {
                    wrong += 1;
                    eprintln!("WRONG {t} {e}");
                } else {
                    ok += 1;
                    errs.push(e / ARCSEC);
                }
            }
            o => {
                fail += 1;
                eprintln!("fail {t}: {o:?} n={} fov={:.1}", fr.xy.len(), fr.fov_rad / DEG);
            }
        }
    }
    times.sort_by(f64::total_cmp);
    errs.sort_by(f64::total_cmp);
    eprintln!(
        "ok {ok} wrong {wrong} fail {fail}; median {:.3} ms p99 {:.3} max {:.3}; err median {:.2} arcsec",
        times[times.len() / 2],
        times[times.len() * 99 / 100],
        times[times.len() - 1],
        errs[errs.len() / 2]
    );
}

#[test]
#[ignore]
fn debug_seed() {
    use rand::seq::SliceRandom;
    let seed: u64 = std::env::var("SEED").unwrap().parse().unwrap();
    let mut r = rng(seed);
    let fr = frame(&mut r, (10.0, 20.0), 2, 30, 0.0);
    let mut perm: Vec<usize> = (0..fr.xy.len()).collect();
    perm.shuffle(&mut r);
    let xy: Vec<[f64; 2]> = perm.iter().map(|&i| fr.xy[i]).collect();
    let o = Optics::Fov { width_px: 1024, height_px: 768, fov_estimate_rad: fr.fov_rad, fov_max_error_rad: 0.0 };
    for x in [&fr.xy, &xy] {
        let out = Solver::new().solve(catalog(), index(), x, None, o, &SolveParams::default(), &mut |_| false).unwrap();
        if let SolveOutcome::Solved(s) = out {
            let b = s.cam_from_icrs.inverse() * Vector3::z();
            eprintln!(
                "n={} f={} rms={} b={:?} tried={}",
                s.matches.len(),
                s.focal_length_px,
                s.rms_residual_rad / ARCSEC,
                b,
                s.candidates_tried
            );
        } else {
            eprintln!("{out:?}");
        }
    }
}

#[test]
#[ignore]
fn breakdown() {
    // Solve time vs candidates/patterns, and the cost of the pieces.
    let nfalse: usize = std::env::var("NFALSE").ok().and_then(|s| s.parse().ok()).unwrap_or(2);
    let idx = index();
    let mut r = rng(1);
    let mut solver = Solver::new();
    let params = SolveParams::default();
    let mut rows = vec![];
    for _ in 0..500 {
        let fr = frame(&mut r, (10.0, 20.0), nfalse, 30, 0.0);
        let o = Optics::Fov {
            width_px: 1024,
            height_px: 768,
            fov_estimate_rad: fr.fov_rad,
            fov_max_error_rad: 0.01 * fr.fov_rad,
        };
        let t1 = std::time::Instant::now();
        let out = solver.solve(catalog(), idx, &fr.xy, None, o, &params, &mut |_| false).unwrap();
        let dt = t1.elapsed().as_secs_f64() * 1e3;
        if let SolveOutcome::Solved(s) = out {
            rows.push((dt, s.patterns_tried, s.candidates_tried, fr.fov_rad / DEG));
        }
    }
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    for q in [0.1, 0.5, 0.9, 0.99, 1.0] {
        let k = ((rows.len() as f64 * q) as usize).min(rows.len() - 1);
        eprintln!("q{q}: {:.3} ms patterns {} candidates {} fov {:.1}", rows[k].0, rows[k].1, rows[k].2, rows[k].3);
    }
    let one: Vec<_> = rows.iter().filter(|r| r.1 == 1 && r.2 == 1).map(|r| r.0).collect();
    eprintln!(
        "solved at the first pattern & candidate: {} of {}, median {:.3} ms",
        one.len(),
        rows.len(),
        one[one.len() / 2]
    );
    let mean_c: f64 = rows.iter().map(|r| r.2 as f64).sum::<f64>() / rows.len() as f64;
    let mean_p: f64 = rows.iter().map(|r| r.1 as f64).sum::<f64>() / rows.len() as f64;
    eprintln!("mean patterns {mean_p:.1} candidates {mean_c:.1}");
}

#[test]
#[ignore]
fn pieces() {
    let idx = index();
    let mut r = rng(1);
    let mut solver = Solver::new();
    let params = SolveParams::default();
    // Find frames solved at the first candidate, then time repeated solves (min of 5 runs of 200).
    let mut frames = vec![];
    while frames.len() < 20 {
        let fr = frame(&mut r, (10.0, 20.0), 2, 30, 0.0);
        let o = Optics::Fov {
            width_px: 1024,
            height_px: 768,
            fov_estimate_rad: fr.fov_rad,
            fov_max_error_rad: 0.01 * fr.fov_rad,
        };
        if let SolveOutcome::Solved(s) = solver.solve(catalog(), idx, &fr.xy, None, o, &params, &mut |_| false).unwrap()
        {
            if s.candidates_tried == 1 && s.patterns_tried == 1 {
                frames.push(fr);
            }
        }
    }
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t = std::time::Instant::now();
        for _ in 0..400 {
            for fr in &frames {
                let o = Optics::Fov {
                    width_px: 1024,
                    height_px: 768,
                    fov_estimate_rad: fr.fov_rad,
                    fov_max_error_rad: 0.01 * fr.fov_rad,
                };
                let _ = solver.solve(catalog(), idx, &fr.xy, None, o, &params, &mut |_| false).unwrap();
            }
        }
        best = best.min(t.elapsed().as_secs_f64() / 8000.0);
    }
    eprintln!("first-candidate solve: {:.2} us", best * 1e6);
    let mut out = Vec::new();
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t = std::time::Instant::now();
        for _ in 0..20 {
            for fr in &frames {
                out.clear();
                catalog()
                    .stars_in_cone(&(fr.truth.inverse() * Vector3::z()), fr.fov_rad * 0.62 * 1.03, &mut out)
                    .unwrap();
            }
        }
        best = best.min(t.elapsed().as_secs_f64() / 400.0);
    }
    eprintln!("cone query: {:.2} us ({} stars)", best * 1e6, out.len());
}

/// Profiling target: the 5 % of 2,000 frames with 10 false stars among 30 that need the most patterns (the p99
/// tail; chosen by pattern count, so the set does not depend on timing noise), re-solved 50 times each
/// (`perf record` this test to see where the time goes).
#[test]
#[ignore]
fn slow_frames() {
    let idx = index();
    let mut r = rng(7);
    let mut solver = Solver::new();
    let params = SolveParams::default();
    let optics = |fr: &Frame| Optics::Fov {
        width_px: 1024,
        height_px: 768,
        fov_estimate_rad: fr.fov_rad,
        fov_max_error_rad: 0.01 * fr.fov_rad,
    };
    let mut by_patterns = vec![];
    for _ in 0..2000 {
        let fr = frame(&mut r, (10.0, 20.0), 10, 30, 0.0);
        let out = solver.solve(catalog(), idx, &fr.xy, None, optics(&fr), &params, &mut |_| false).unwrap();
        let patterns = match out {
            SolveOutcome::Solved(s) => s.patterns_tried,
            _ => usize::MAX,
        };
        by_patterns.push((patterns, fr));
    }
    by_patterns.sort_by_key(|p| std::cmp::Reverse(p.0));
    let slow: Vec<_> = by_patterns.into_iter().take(100).map(|(_, f)| f).collect();
    let t = std::time::Instant::now();
    let (mut pat, mut cand) = (0usize, 0usize);
    for _ in 0..50 {
        for fr in &slow {
            if let SolveOutcome::Solved(s) =
                solver.solve(catalog(), idx, &fr.xy, None, optics(fr), &params, &mut |_| false).unwrap()
            {
                pat += s.patterns_tried;
                cand += s.candidates_tried;
            }
        }
    }
    let n = 50.0 * slow.len() as f64;
    let dt = t.elapsed().as_secs_f64();
    eprintln!(
        "slowest 5 %: {:.3} ms per solve, {:.0} patterns, {:.0} candidates, {:.3} us per pattern",
        dt * 1e3 / n,
        pat as f64 / n,
        cand as f64 / n,
        dt * 1e6 / pat as f64
    );
}
