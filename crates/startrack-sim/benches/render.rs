//! Criterion bench of the simulator: one 1024 x 1024 frame with 50 stars and every noise source on
//! (photon noise, sky, dark current + DSNU, PRNU, hot pixels, cosmic-ray hits, read noise, bias, gain, ADC,
//! full well), on one core. Target: <= 10 ms. Variants isolate the cost of the parts.
//!
//! Run: `cargo bench -p startrack-sim --bench render`

#![allow(clippy::expect_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use startrack_sim::{GaussianPsf, RenderOptions, Sensor, SensorParams, Simulator, Star};
use std::hint::black_box;

fn stars(n: usize, smear: bool) -> Vec<Star> {
    (0..n)
        .map(|k| {
            let x = 20.0 + (k as f64 * 197.31) % 980.0;
            let y = 20.0 + (k as f64 * 389.77) % 980.0;
            let s = Star::new(k as u64, x, y, 2_000.0 * (1.0 + (k % 7) as f64 * 3.0));
            if smear { s.moving_to([x + 6.0, y + 3.0]) } else { s }
        })
        .collect()
}

fn all_on() -> SensorParams {
    SensorParams { cosmic_hits_per_frame: 5.0, ..SensorParams::default() }
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("render_1024x1024_50_stars");
    let cases: [(&str, SensorParams, bool, bool); 5] = [
        ("all_noise_on", all_on(), false, false),
        ("all_noise_on_smeared_6px", all_on(), true, false),
        ("all_noise_on_keep_electrons", all_on(), false, true),
        (
            "uniform_background_no_fixed_pattern",
            SensorParams { dsnu_e_per_s: 0.0, prnu_rms: 0.0, hot_pixel_fraction: 0.0, ..all_on() },
            false,
            false,
        ),
        ("noise_free", SensorParams::ideal(), false, false),
    ];
    for (name, params, smear, keep) in cases {
        let sensor = Sensor::new(params, 1024, 1024, 7).expect("valid sensor");
        let psf = GaussianPsf::new(1.2).expect("valid psf");
        let mut sim = Simulator::new(sensor, Box::new(psf)).expect("simulator");
        let st = stars(50, smear);
        let opts = RenderOptions { keep_electrons: keep, shot_noise: name != "noise_free", ..RenderOptions::default() };
        let mut frame = sim.render(&st, &opts, 0).expect("frame");
        let mut seed = 0u64;
        g.bench_function(name, |b| {
            b.iter(|| {
                seed += 1;
                sim.render_into(black_box(&st), &opts, seed, &mut frame).expect("frame");
                black_box(frame.dn[12345])
            })
        });
    }
    g.finish();
}

criterion_group! { name = benches; config = Criterion::default().sample_size(30); targets = bench }
criterion_main!(benches);
