//! The lost-in-space solver on arbitrary centroid arrays and camera parameters, against the packaged catalog
//! and its 10-30 deg index: centroids are a real star field (kept, moved, dropped, reordered, with false stars
//! and non-finite values mixed in) or anything; optics a calibrated camera near the true one (distortion, tilt,
//! any field replaced by anything) or an FOV estimate; settings near the defaults; sigmas of any length and
//! value. Must never panic; a solution must refer to real centroids and catalog stars.
#![no_main]

use arbitrary::{Result, Unstructured};
use libfuzzer_sys::fuzz_target;
use startrack::camera::Camera;
use startrack::identify::{Optics, SolveOutcome, Solver};
use startrack::units::DEG;
use startrack_fuzz::configs::solve_params;
use startrack_fuzz::pick::{SPECIAL_F64, f64_in, f64_near};
use startrack_fuzz::scene::{attitude, camera_params_near, field, pinhole};
use startrack_fuzz::sky::{catalog, index};

/// Largest candidate budget of one solve (the CLI bounds a solve by its timeout; this keeps an input fast).
const MAX_CANDIDATES: usize = 600;

fn centroids(u: &mut Unstructured<'_>, cam: &Camera) -> Result<Vec<[f64; 2]>> {
    let (w, h) = (f64::from(cam.width_px()), f64::from(cam.height_px()));
    let mut xy = Vec::new();
    if u.ratio(3u8, 4)? {
        let q = attitude(u)?;
        let mag = f64_in(u, 3.0, 8.0)?;
        let noise_px = f64_in(u, 0.0, 3.0)?;
        for s in field(catalog(), cam, &q, mag).iter().take(u.int_in_range(0..=120)?) {
            if u.ratio(1u8, 10)? {
                continue; // a missed star
            }
            let d =
                |u: &mut Unstructured<'_>| -> Result<f64> { Ok(noise_px * (f64::from(u.arbitrary::<i8>()?) / 128.0)) };
            xy.push([s.pixel[0] + d(u)?, s.pixel[1] + d(u)?]);
        }
    }
    for _ in 0..u.int_in_range(0..=40)? {
        let p = match u.int_in_range(0u8..=5)? {
            0..=3 => [f64_in(u, -0.1 * w, 1.1 * w)?, f64_in(u, -0.1 * h, 1.1 * h)?],
            4 => [SPECIAL_F64[u.choose_index(SPECIAL_F64.len())?], f64_in(u, 0.0, h)?],
            _ => [f64::from_bits(u.arbitrary()?), f64::from_bits(u.arbitrary()?)],
        };
        let at = u.int_in_range(0..=xy.len())?;
        xy.insert(at, p);
    }
    // Duplicates and swaps (the brightness order is a hint, not a promise).
    for _ in 0..u.int_in_range(0..=6)? {
        if xy.len() >= 2 {
            let (a, b) = (u.choose_index(xy.len())?, u.choose_index(xy.len())?);
            if u.arbitrary()? { xy.swap(a, b) } else { xy[a] = xy[b] }
        }
    }
    Ok(xy)
}

fn run(u: &mut Unstructured<'_>) -> Result<()> {
    let (cat, idx) = (catalog(), index());
    let w = [1024u32, 640, 2048, 256, 4000][u.choose_index(5)?];
    let h = [768u32, 480, 2048, 256, 100][u.choose_index(5)?];
    let fov_rad = f64_in(u, 8.0, 35.0)? * DEG;
    let Some(truth_cam) = pinhole(w, h, fov_rad) else { return Ok(()) };
    let xy = centroids(u, &truth_cam)?;
    let sigma: Option<Vec<f64>> = if u.arbitrary()? {
        let n = if u.ratio(1u8, 8)? { u.int_in_range(0..=xy.len() + 2)? } else { xy.len() };
        Some((0..n).map(|_| f64_near(u, 0.3)).collect::<Result<_>>()?)
    } else {
        None
    };
    let params = solve_params(u, MAX_CANDIDATES)?;
    let budget = u.int_in_range(0..=MAX_CANDIDATES)?;
    let cam = Camera::new(camera_params_near(u, truth_cam.params())?);
    let optics = match (&cam, u.arbitrary::<bool>()?) {
        (Ok(c), true) => Optics::Camera(c),
        _ => Optics::Fov {
            width_px: if u.ratio(1u8, 16)? { u.arbitrary()? } else { w },
            height_px: if u.ratio(1u8, 16)? { u.arbitrary()? } else { h },
            fov_estimate_rad: f64_near(u, fov_rad)?,
            fov_max_error_rad: f64_near(u, 0.1 * fov_rad)?,
        },
    };
    if std::env::var_os("FUZZ_DEBUG").is_some() {
        eprintln!(
            "{} centroids {xy:?}\nsigma {sigma:?}\noptics {optics:?}\nparams {params:?}\nbudget {budget}",
            xy.len()
        );
    }
    let mut solver = Solver::new();
    for _ in 0..u.int_in_range(1..=2)? {
        let out = solver.solve(cat, idx, &xy, sigma.as_deref(), optics, &params, &mut |n| n >= budget);
        if let Ok(SolveOutcome::Solved(s)) = out {
            assert!(s.cam_from_icrs.coords.iter().all(|c| c.is_finite()), "non-finite attitude {s:?}");
            for m in &s.matches {
                assert!(m.centroid_index < xy.len() && m.catalog_index < cat.len(), "match out of range {m:?}");
            }
        }
    }
    Ok(())
}

fuzz_target!(|data: &[u8]| {
    let _ = run(&mut Unstructured::new(data));
});
