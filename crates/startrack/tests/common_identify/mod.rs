//! Shared helpers of the identification tests: the shipped catalog, one index per test binary, and synthetic
//! centroid sets projected from the catalog with `field.rs` (noise, false stars, magnitude errors).
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::sync::OnceLock;

use nalgebra::{Quaternion, UnitQuaternion};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use startrack::camera::{Camera, CameraParams, focal_length_px_from_fov};
use startrack::catalog::Catalog;
use startrack::field::stars_in_field;
use startrack::identify::{IndexParams, PatternIndex};
use startrack::units::DEG;

pub fn catalog() -> &'static Catalog {
    static C: OnceLock<Catalog> = OnceLock::new();
    C.get_or_init(|| {
        let p = concat!(env!("CARGO_MANIFEST_DIR"), "/../../python/startrack/data/hip_v7.5_j2027.stcat");
        Catalog::open(p).unwrap()
    })
}

/// The 10-30 deg index (built once per test binary).
pub fn index() -> &'static PatternIndex {
    static I: OnceLock<PatternIndex> = OnceLock::new();
    I.get_or_init(|| {
        let mut p = IndexParams::for_fov_range(10.0 * DEG, 30.0 * DEG);
        // Exploration only (the tests use the defaults): STARTRACK_RATIO_BINS overrides the bin count.
        if let Some(b) = std::env::var("STARTRACK_RATIO_BINS").ok().and_then(|s| s.parse().ok()) {
            p.ratio_bins = b;
        }
        PatternIndex::build(catalog(), &p).unwrap()
    })
}

/// A synthetic frame: centroids brightest first, with the truth.
pub struct Frame {
    pub camera: Camera,
    pub fov_rad: f64,
    pub truth: UnitQuaternion<f64>,
    pub xy: Vec<[f64; 2]>,
    /// Per centroid: the HIP number of the star, or 0 for a false star.
    pub hip: Vec<u32>,
}

pub fn random_attitude(rng: &mut impl Rng) -> UnitQuaternion<f64> {
    let n = Normal::new(0.0, 1.0).unwrap();
    let q = Quaternion::new(n.sample(rng), n.sample(rng), n.sample(rng), n.sample(rng));
    UnitQuaternion::from_quaternion(q)
}

/// A frame at a random attitude: FOV uniform in `fov_deg`, 1024x768, centroid noise uniform in 0.1-0.3 px,
/// magnitude errors of `mag_sigma`, `n_false` false stars at random positions and ranks, `n_total` centroids.
pub fn frame(rng: &mut ChaCha8Rng, fov_deg: (f64, f64), n_false: usize, n_total: usize, mag_sigma: f64) -> Frame {
    let fov_rad = rng.random_range(fov_deg.0..fov_deg.1) * DEG;
    let f = focal_length_px_from_fov(fov_rad, 1024.0).unwrap();
    let camera = Camera::new(CameraParams::pinhole(1024, 768, f)).unwrap();
    let truth = random_attitude(rng);
    let stars = stars_in_field(catalog(), &camera, &truth, None).unwrap();
    let noise_px = rng.random_range(0.1..0.3);
    let pn = Normal::new(0.0, noise_px).unwrap();
    let mn = Normal::new(0.0, mag_sigma.max(1e-12)).unwrap();
    let mut obs: Vec<(f64, [f64; 2], u32)> = stars
        .iter()
        .map(|s| {
            let m = f64::from(s.mag_v) + if mag_sigma > 0.0 { mn.sample(rng) } else { 0.0 };
            (m, [s.pixel[0] + pn.sample(rng), s.pixel[1] + pn.sample(rng)], s.hip)
        })
        .collect();
    obs.sort_by(|a, b| a.0.total_cmp(&b.0));
    obs.truncate(n_total.saturating_sub(n_false));
    let n_true = obs.len();
    for _ in 0..n_false {
        let rank = rng.random_range(0..=obs.len());
        let m = if n_true == 0 { 0.0 } else { obs.get(rank).map_or(obs[obs.len() - 1].0, |o| o.0) };
        obs.insert(rank, (m, [rng.random_range(0.0..1024.0), rng.random_range(0.0..768.0)], 0));
    }
    Frame { camera, fov_rad, truth, xy: obs.iter().map(|o| o.1).collect(), hip: obs.iter().map(|o| o.2).collect() }
}

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}
