//! Tracker steps with arbitrary time stamps and scenes: a 256 x 256 px, 12 deg camera over the packaged
//! catalog, frames rendered from the true attitude (a slew at an input rate, with jumps), extra spots from the
//! input (false stars, hits), hidden stars, lens-cap and repeated frames, NaN/inf pixels, frames of the wrong
//! size; time stamps increasing, repeated, decreasing, non-finite or huge; tracker and acquirer settings near
//! their defaults; the prior-based or the lost-in-space acquirer. Must never panic, and an output labelled
//! valid must carry a finite attitude near the truth.
#![no_main]

use std::sync::Arc;

use arbitrary::{Result, Unstructured};
use libfuzzer_sys::fuzz_target;
use nalgebra::{UnitQuaternion, Vector3};
use startrack::camera::Camera;
use startrack::detect::image::{AnyFrame, Frame};
use startrack::identify::SolveParams;
use startrack::track::{AnyAcquirer, LostInSpaceAcquirer, PriorAcquirer, Tracker};
use startrack::units::DEG;
use startrack_fuzz::configs::{prior_acquirer_config, tracker_config};
use startrack_fuzz::pick::{SPECIAL_F64, f64_in, f64_near};
use startrack_fuzz::render::{add_spot, to_u16};
use startrack_fuzz::scene::{attitude, field, pinhole};
use startrack_fuzz::sky::{catalog_arc, index_arc};

const W: usize = 256;
const FOV_DEG: f64 = 12.0;
const BACKGROUND_DN: f64 = 100.0;
/// Total DN of a V = 6 star.
const FLUX_V6_DN: f64 = 20000.0;
/// A valid output farther than this from the truth is a wrong attitude reported as right.
const MAX_VALID_ERROR_RAD: f64 = 1.0 * DEG;

/// The frame at attitude `q`, with the input's extras, as `f64` DN.
fn render(u: &mut Unstructured<'_>, cam: &Camera, q: &UnitQuaternion<f64>) -> Result<Vec<f64>> {
    let n_noise = u.int_in_range(0..=256)?;
    let noise = u.bytes(n_noise)?.to_vec();
    let mut img: Vec<f64> = (0..W * W)
        .map(|k| BACKGROUND_DN + noise.get(k % noise.len().max(1)).map_or(0.0, |&b| f64::from(b % 16) - 7.5))
        .collect();
    if !u.ratio(1u8, 16)? {
        // Not a lens cap: the sky, some stars hidden.
        let hide = u.int_in_range(0..=3usize)?;
        for s in field(catalog_arc(), cam, q, 8.0).iter().skip(hide) {
            let flux = FLUX_V6_DN * 10f64.powf(-0.4 * (f64::from(s.mag_v) - 6.0));
            add_spot(&mut img, W, s.pixel[0], s.pixel[1], flux, 1.0);
        }
    }
    for _ in 0..u.int_in_range(0..=8)? {
        let (x, y) = (f64_in(u, -5.0, W as f64 + 5.0)?, f64_in(u, -5.0, W as f64 + 5.0)?);
        add_spot(&mut img, W, x, y, f64_near(u, 20000.0)?, f64_in(u, 0.1, 3.0)?);
    }
    for _ in 0..u.int_in_range(0..=4)? {
        let k = u.choose_index(img.len())?;
        img[k] = SPECIAL_F64[u.choose_index(SPECIAL_F64.len())?];
    }
    Ok(img)
}

/// The next time stamp: usually a little after `t`, sometimes the same, earlier, huge or not a number.
fn next_time(u: &mut Unstructured<'_>, t: f64) -> Result<f64> {
    Ok(match u.int_in_range(0u8..=15)? {
        0..=10 => t + f64_in(u, 0.001, 0.5)?,
        11 => t,
        12 => t - f64_in(u, 0.0, 10.0)?,
        13 => t + f64_near(u, 100.0)?,
        14 => SPECIAL_F64[u.choose_index(SPECIAL_F64.len())?],
        _ => f64::from_bits(u.arbitrary()?),
    })
}

fn acquirer(u: &mut Unstructured<'_>, q0: &UnitQuaternion<f64>) -> Result<Option<AnyAcquirer>> {
    if u.ratio(1u8, 4)? {
        let params = SolveParams { max_candidates: u.int_in_range(0..=300)?, ..SolveParams::default() };
        let cfg = tracker_config(u)?.detect;
        if std::env::var_os("FUZZ_DEBUG").is_some() {
            eprintln!("lost-in-space acquirer {cfg:?} {params:?}");
        }
        return Ok(LostInSpaceAcquirer::new(cfg, Arc::clone(index_arc()), params)
            .ok()
            .map(|a| AnyAcquirer::LostInSpace(Box::new(a))));
    }
    // A prior off by up to ~0.6 deg (a sun sensor), none, or anything.
    let prior = match u.int_in_range(0u8..=7)? {
        0..=5 => {
            let e = Vector3::new(f64_in(u, -0.6, 0.6)?, f64_in(u, -0.6, 0.6)?, f64_in(u, -0.6, 0.6)?) * DEG;
            Some(UnitQuaternion::from_scaled_axis(e) * q0)
        }
        6 => None,
        _ => Some(attitude(u)?),
    };
    let cfg = prior_acquirer_config(u, prior)?;
    if std::env::var_os("FUZZ_DEBUG").is_some() {
        eprintln!("prior acquirer {cfg:?}");
    }
    Ok(PriorAcquirer::new(cfg).ok().map(|a| AnyAcquirer::Prior(Box::new(a))))
}

fn run(u: &mut Unstructured<'_>) -> Result<()> {
    let Some(cam) = pinhole(W as u32, W as u32, FOV_DEG * DEG) else { return Ok(()) };
    let q0 = attitude(u)?;
    let Some(acq) = acquirer(u, &q0)? else { return Ok(()) };
    let Ok(mut tr) = Tracker::new(tracker_config(u)?, Arc::clone(catalog_arc()), cam.clone(), acq) else {
        return Ok(());
    };
    let debug = std::env::var_os("FUZZ_DEBUG").is_some();
    if debug {
        eprintln!("q0 {q0:?}\ntracker {:?}", tr.config());
    }
    let omega = Vector3::new(f64_in(u, -1.0, 1.0)?, f64_in(u, -1.0, 1.0)?, f64_in(u, -1.0, 1.0)?) * DEG;
    let (mut t, mut truth) = (0.0f64, q0);
    let (mut prev, mut prev_truth): (Vec<u16>, _) = (Vec::new(), q0);
    for _ in 0..u.int_in_range(1..=8)? {
        let t_next = next_time(u, t)?;
        let dt = if (t_next - t).is_finite() { (t_next - t).clamp(-1e3, 1e3) } else { 0.0 };
        truth = UnitQuaternion::from_scaled_axis(-omega * dt) * truth;
        if u.ratio(1u8, 12)? {
            truth = attitude(u)?; // a jump the windows cannot follow
        }
        if u.ratio(1u8, 32)? {
            tr.reset();
        }
        let mut seen = truth;
        let out = match u.int_in_range(0u8..=15)? {
            // The previous frame again (a stuck camera): what it shows is the previous attitude.
            0 if !prev.is_empty() => {
                seen = prev_truth;
                let Ok(f) = Frame::contiguous(&prev, W, W) else { return Ok(()) };
                tr.step(&AnyFrame::U16(f), t_next)
            }
            // A frame of another size: an error naming the sizes.
            1 => {
                let small = vec![100u16; 64 * 64];
                let Ok(f) = Frame::contiguous(&small, 64, 64) else { return Ok(()) };
                assert!(tr.step(&AnyFrame::U16(f), t_next).is_err());
                continue;
            }
            2 | 3 => {
                let img: Vec<f32> = render(u, &cam, &truth)?.iter().map(|&v| v as f32).collect();
                let Ok(f) = Frame::contiguous(&img, W, W) else { return Ok(()) };
                tr.step(&AnyFrame::F32(f), t_next)
            }
            _ => {
                prev = render(u, &cam, &truth)?.iter().map(|&v| to_u16(v)).collect();
                prev_truth = truth;
                let Ok(f) = Frame::contiguous(&prev, W, W) else { return Ok(()) };
                tr.step(&AnyFrame::U16(f), t_next)
            }
        };
        if debug {
            eprintln!("t {t_next}: truth {seen:?} -> {out:?}");
        }
        match out {
            Ok(o) if o.is_valid() => {
                let q = o.cam_from_icrs.unwrap_or_else(|| panic!("valid output without an attitude: {o:?}"));
                assert!(q.coords.iter().all(|c| c.is_finite()), "valid output with a non-finite attitude {o:?}");
                let err = q.angle_to(&seen);
                assert!(err < MAX_VALID_ERROR_RAD, "valid output {:.3} deg from the truth: {o:?}", err / DEG);
            }
            Ok(_) => {}
            Err(_) => assert!(!t_next.is_finite(), "step at t = {t_next} refused"),
        }
        if t_next.is_finite() {
            t = t_next.clamp(-1e12, 1e12);
        }
    }
    Ok(())
}

fuzz_target!(|data: &[u8]| {
    let _ = run(&mut Unstructured::new(data));
});
