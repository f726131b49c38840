//! Renders N frames of a case and prints the wall time per frame; run under `perf stat -e task-clock` for CPU time
//! on a loaded machine: `cargo build --release -p startrack-sim --example time_render && perf stat -e task-clock
//! target/release/examples/time_render all 300` (cases: all, uniform, free, calib).
#![allow(clippy::unwrap_used)]
use startrack_sim::{GaussianPsf, RenderOptions, Sensor, SensorParams, Simulator, Star};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let case = args.get(1).map(String::as_str).unwrap_or("all");
    if case == "calib" {
        calib();
        return;
    }
    let n: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100);
    let params = match case {
        "free" => SensorParams::ideal(),
        "uniform" => SensorParams {
            dsnu_e_per_s: 0.0,
            prnu_rms: 0.0,
            hot_pixel_fraction: 0.0,
            cosmic_hits_per_frame: 5.0,
            ..SensorParams::default()
        },
        _ => SensorParams { cosmic_hits_per_frame: 5.0, ..SensorParams::default() },
    };
    let t0 = std::time::Instant::now();
    let sensor = Sensor::new(params, 1024, 1024, 7).unwrap();
    println!("sensor build {:.1} ms", t0.elapsed().as_secs_f64() * 1e3);
    let mut sim = Simulator::new(sensor, Box::new(GaussianPsf::new(1.2).unwrap())).unwrap();
    let stars: Vec<Star> = (0..50)
        .map(|k| Star::new(k, 20.0 + (k as f64 * 197.31) % 980.0, 20.0 + (k as f64 * 389.77) % 980.0, 5000.0))
        .collect();
    let opts = RenderOptions { shot_noise: case != "free", ..RenderOptions::default() };
    let mut frame = sim.render(&stars, &opts, 0).unwrap();
    let t = std::time::Instant::now();
    for s in 0..n {
        sim.render_into(&stars, &opts, s, &mut frame).unwrap();
    }
    println!("{case}: {:.3} ms/frame wall", t.elapsed().as_secs_f64() * 1e3 / n as f64);
}

fn calib() {
    use rand::{Rng, SeedableRng};
    let mut out = vec![0u16; 1 << 20];
    let base = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let t = std::time::Instant::now();
    for _ in 0..100 {
        for row in 0..1024 {
            let mut rng = base.clone();
            rng.set_stream(row as u64);
            for v in &mut out[row * 1024..(row + 1) * 1024] {
                *v = (rng.next_u64() >> 50) as u16;
            }
        }
    }
    println!("calib rng+store: {:.3} ms/frame wall", t.elapsed().as_secs_f64() * 10.0);
}
