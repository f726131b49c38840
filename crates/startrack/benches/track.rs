//! Per-frame cost of tracking (windowed) against full-frame acquisition on a 1024 x 1024 u16 frame, ~20 stars
//! tracked. The acquisition measured is the stand-in (`PriorAcquirer`: full-frame detection + offset vote +
//! QUEST), a lower bound of a lost-in-space solve (which adds pattern identification).
#![allow(clippy::unwrap_used, missing_docs)]

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use startrack::attitude::pointing::{Pointing, cam_from_icrs_from_pointing};
use startrack::camera::{Camera, CameraParams, focal_length_px_from_fov};
use startrack::catalog::Catalog;
use startrack::detect::image::{AnyFrame, Frame};
use startrack::field::stars_in_field;
use startrack::track::{AcquireContext, Acquirer, PriorAcquirer, PriorAcquirerConfig, Tracker, TrackerConfig};
use startrack::units::DEG;

const W: usize = 1024;

fn cdf(a: f64) -> f64 {
    0.5 * (1.0 + libm::erf(a / std::f64::consts::SQRT_2))
}

fn setup() -> (Arc<Catalog>, Camera, Vec<u16>, nalgebra::UnitQuaternion<f64>) {
    let p = concat!(env!("CARGO_MANIFEST_DIR"), "/../../python/startrack/data/hip_v7.5_j2027.stcat");
    let cat = Arc::new(Catalog::open(p).unwrap());
    let cam =
        Camera::new(CameraParams::pinhole(W as u32, W as u32, focal_length_px_from_fov(20.0 * DEG, W as f64).unwrap()))
            .unwrap();
    let q = cam_from_icrs_from_pointing(&Pointing { ra_rad: 83.0 * DEG, dec_rad: -5.0 * DEG, roll_rad: 0.3 }).unwrap();
    let mut img = vec![100.0; W * W];
    for s in stars_in_field(&cat, &cam, &q, Some(8.0)).unwrap() {
        let flux = 6000.0 * 10f64.powf(-0.4 * (f64::from(s.mag_v) - 6.0));
        let (cx, cy) = (s.pixel[0], s.pixel[1]);
        for j in ((cy - 6.0).max(0.0) as usize)..((cy + 6.0) as usize).min(W) {
            for i in ((cx - 6.0).max(0.0) as usize)..((cx + 6.0) as usize).min(W) {
                let fx = cdf(i as f64 + 1.0 - cx) - cdf(i as f64 - cx);
                let fy = cdf(j as f64 + 1.0 - cy) - cdf(j as f64 - cy);
                img[j * W + i] += flux * fx * fy;
            }
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let n = Normal::new(0.0, 1.0).unwrap();
    let img = img
        .iter()
        .map(|&m: &f64| {
            (m + ((m - 100.0).max(0.0) + 9.0).sqrt() * n.sample(&mut rng)).round().clamp(0.0, 65535.0) as u16
        })
        .collect();
    (cat, cam, img, q)
}

fn bench(c: &mut Criterion) {
    let (cat, cam, img, q) = setup();
    let frame = Frame::contiguous(&img, W, W).unwrap();
    let any = AnyFrame::U16(frame);
    let mut tcfg = TrackerConfig::default();
    tcfg.detect.gain_e_per_dn = Some(1.0);
    let mut acfg = PriorAcquirerConfig { prior: Some(q), ..Default::default() };
    acfg.detect.gain_e_per_dn = Some(1.0);
    let mut tr = Tracker::new(tcfg, cat.clone(), cam.clone(), PriorAcquirer::new(acfg).unwrap()).unwrap();
    let mut t = 0.0;
    for _ in 0..10 {
        t += 0.1;
        let o = tr.step(&any, t).unwrap();
        assert!(o.is_valid());
    }
    let o = tr.step(&any, t + 0.1).unwrap();
    t += 0.1;
    eprintln!("tracking: state {:?}, {} windows, {} matched", o.state, o.n_windows, o.n_matched);
    c.bench_function("track_step_windowed_20_stars", |b| {
        b.iter(|| {
            t += 0.1;
            black_box(tr.step(black_box(&any), t).unwrap())
        })
    });
    let mut acq = PriorAcquirer::new(acfg).unwrap();
    let ctx = AcquireContext { catalog: &cat, camera: &cam, time_s: 0.0, hint: None };
    c.bench_function("acquire_full_frame_standin", |b| b.iter(|| black_box(acq.acquire(black_box(&any), &ctx))));
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = bench
}
criterion_main!(benches);
