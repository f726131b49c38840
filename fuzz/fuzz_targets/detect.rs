//! Detection on arbitrary frames: sizes 1..=256 px a side with padded strides, every pixel type, pixels from
//! the input (noise, Gaussian spots, NaN/inf/extremes), any detector settings; the windowed mode on arbitrary
//! windows; the centroid estimators on arbitrary stamps. Must never panic; results must be well formed.
#![no_main]

use arbitrary::{Result, Unstructured};
use libfuzzer_sys::fuzz_target;
use startrack::detect::centroid::{CentroidOptions, Method, NoiseModel, Stamp, measure};
use startrack::detect::image::{AnyFrame, Frame};
use startrack::detect::{Detections, Detector, Window};
use startrack_fuzz::configs::detect_config;
use startrack_fuzz::pick::{SPECIAL_F64, f64_in, f64_near};
use startrack_fuzz::render::{add_spot, to_u16};

/// The frame's pixels as `f64`, `stride` per row, `len` in all.
fn pixels(u: &mut Unstructured<'_>, w: usize, h: usize, stride: usize, len: usize) -> Result<Vec<f64>> {
    let base = f64_in(u, 0.0, 70000.0)?;
    let amp = f64_in(u, 0.0, 300.0)?;
    let n_noise = u.int_in_range(0..=512)?;
    let noise = u.bytes(n_noise)?.to_vec();
    let mut img: Vec<f64> = (0..len)
        .map(|k| if noise.is_empty() { base } else { base + amp * (f64::from(noise[k % noise.len()]) - 128.0) / 128.0 })
        .collect();
    for _ in 0..u.int_in_range(0..=40)? {
        let x = f64_in(u, -8.0, w as f64 + 8.0)?;
        let y = f64_in(u, -8.0, h as f64 + 8.0)?;
        let flux = f64_near(u, 5000.0)?;
        let sigma = f64_in(u, 0.1, 4.0)?;
        // Spots are drawn on the padded width so that they also reach the stride padding.
        add_spot(&mut img, stride, x, y, flux, sigma);
    }
    for _ in 0..u.int_in_range(0..=16)? {
        let k = u.choose_index(len)?;
        img[k] = SPECIAL_F64[u.choose_index(SPECIAL_F64.len())?];
    }
    // A saturated or non-finite block (a bright planet, a dead region).
    if u.ratio(1u8, 4)? {
        let v = SPECIAL_F64[u.choose_index(SPECIAL_F64.len())?];
        let (bw, bh) = (u.int_in_range(1..=w)?, u.int_in_range(1..=h)?);
        let (x0, y0) = (u.int_in_range(0..=w - bw)?, u.int_in_range(0..=h - bh)?);
        for j in y0..y0 + bh {
            for i in x0..x0 + bw {
                img[j * stride + i] = v;
            }
        }
    }
    Ok(img)
}

fn check(d: &Detections, max_stars: usize) {
    assert!(d.stars.len() <= max_stars, "{} stars, max_stars {max_stars}", d.stars.len());
    for s in &d.stars {
        assert!(s.x_px.is_finite() && s.y_px.is_finite(), "non-finite centroid {s:?}");
    }
}

fn detect_one(u: &mut Unstructured<'_>, det: &mut Detector, out: &mut Detections) -> Result<()> {
    let w = u.int_in_range(1..=256usize)?;
    let h = u.int_in_range(1..=256usize)?;
    let stride = w + u.int_in_range(0..=7usize)?;
    let need = (h - 1) * stride + w;
    // Now and then a buffer too short for the claimed shape (an error, not a read past the end).
    let len = if u.ratio(1u8, 32)? { need - u.int_in_range(1..=need)? + 1 } else { need };
    let img = pixels(u, w, h, stride, need)?;
    let dtype = u.int_in_range(0u8..=3)?;
    let (u8s, u16s, f32s);
    let frame = match dtype {
        0 => {
            u8s = img[..len].iter().map(|&v| to_u16(v).min(255) as u8).collect::<Vec<_>>();
            Frame::new(&u8s, w, h, stride).map(AnyFrame::U8)
        }
        1 => {
            u16s = img[..len].iter().map(|&v| to_u16(v)).collect::<Vec<_>>();
            Frame::new(&u16s, w, h, stride).map(AnyFrame::U16)
        }
        2 => {
            f32s = img[..len].iter().map(|&v| v as f32).collect::<Vec<_>>();
            Frame::new(&f32s, w, h, stride).map(AnyFrame::F32)
        }
        _ => Frame::new(&img[..len], w, h, stride).map(AnyFrame::F64),
    };
    let Ok(frame) = frame else {
        assert!(len < need, "a {w} x {h} frame with stride {stride} and {len} pixels refused");
        return Ok(());
    };
    det.detect_any_into(&frame, out);
    check(out, det.config().max_stars);
    // More stars of the same frame reuse the scan and the measurements, and must equal a fresh detection with
    // that many (Debug text: NaN fields).
    if u.ratio(1u8, 4)? {
        let more = u.int_in_range(1..=400usize)?;
        let mut again = Detections::default();
        det.detect_more_any_into(&frame, more, &mut again);
        check(&again, more);
        if let Ok(mut fresh) = Detector::new(startrack::detect::DetectConfig { max_stars: more, ..*det.config() }) {
            let f = fresh.detect_any(&frame);
            assert_eq!(
                format!("{again:?}"),
                format!("{f:?}"),
                "detect_more_into({more}) differs from a fresh detection"
            );
        }
    }
    let mut windows = Vec::new();
    for _ in 0..u.int_in_range(0..=8)? {
        let win = if u.arbitrary()? {
            Window { x0: u.arbitrary()?, y0: u.arbitrary()?, width: u.arbitrary()?, height: u.arbitrary()? }
        } else {
            let x = f64_in(u, -20.0, w as f64 + 20.0)?;
            let y = f64_in(u, -20.0, h as f64 + 20.0)?;
            match Window::around(x, y, u.int_in_range(0..=64)?) {
                Ok(win) => win,
                Err(_) => continue,
            }
        };
        windows.push(win);
    }
    let mut results = Vec::new();
    det.measure_windows_any(&frame, &windows, &mut results);
    assert_eq!(results.len(), windows.len());
    Ok(())
}

/// The estimators directly, on a stamp of arbitrary shape and values with any noise model.
fn stamp_one(u: &mut Unstructured<'_>) -> Result<()> {
    let (sw, sh) = (u.int_in_range(0..=70usize)?, u.int_in_range(0..=70usize)?);
    let n = (sw * sh).saturating_sub(if u.ratio(1u8, 8)? { 1 } else { 0 });
    let base = f64_in(u, 0.0, 1000.0)?;
    let mut values = vec![base; n];
    for _ in 0..u.int_in_range(0..=4)? {
        let (x, y) = (f64_in(u, -2.0, sw as f64 + 2.0)?, f64_in(u, -2.0, sh as f64 + 2.0)?);
        add_spot(&mut values, sw.max(1), x, y, f64_near(u, 2000.0)?, f64_in(u, 0.1, 4.0)?);
    }
    for _ in 0..u.int_in_range(0..=4)? {
        if n > 0 {
            let k = u.choose_index(n)?;
            values[k] = SPECIAL_F64[u.choose_index(SPECIAL_F64.len())?];
        }
    }
    let stamp = Stamp { values: &values, w: sw, h: sh, x0: f64_near(u, 10.0)?, y0: f64_near(u, 10.0)? };
    let noise = NoiseModel {
        background_dn: f64_near(u, base)?,
        sigma_dn: f64_near(u, 3.0)?,
        gain_e_per_dn: if u.arbitrary()? { Some(f64_near(u, 1.0)?) } else { None },
    };
    let opts = CentroidOptions {
        method: [Method::Roi, Method::Iwc, Method::Fit][u.choose_index(3)?],
        psf_sigma_px: if u.arbitrary()? { Some(f64_near(u, 1.0)?) } else { None },
        fit_background: u.arbitrary()?,
    };
    let _ = measure(&stamp, &noise, &opts);
    if let Some(s) = startrack::detect::centroid::check::fit_width(
        &stamp,
        &noise,
        f64_near(u, 10.0 + sw as f64 / 2.0)?,
        f64_near(u, 10.0 + sh as f64 / 2.0)?,
        f64_near(u, 1.0)?,
    ) {
        assert!(s.is_finite() && s >= 0.3, "fitted width {s}");
    }
    Ok(())
}

fn run(u: &mut Unstructured<'_>) -> Result<()> {
    if u.ratio(1u8, 8)? {
        return stamp_one(u);
    }
    let Ok(mut det) = Detector::new(detect_config(u)?) else { return Ok(()) };
    let mut out = Detections::default();
    // Two frames through one detector: its buffers are reused across sizes and pixel types.
    for _ in 0..u.int_in_range(1..=2)? {
        detect_one(u, &mut det, &mut out)?;
    }
    Ok(())
}

fuzz_target!(|data: &[u8]| {
    let _ = run(&mut Unstructured::new(data));
});
