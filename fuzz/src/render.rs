//! Gaussian spots drawn into a row-major `f64` frame (a star or a hit, in the project's pixel convention).

/// Adds a circular Gaussian of total `flux_dn` and width `sigma_px` centred at `(x_px, y_px)` to `img`
/// (`width` columns), over the pixels within 4 sigma (at most 15 px either side). Non-finite or absurd
/// parameters draw nothing.
pub fn add_spot(img: &mut [f64], width: usize, x_px: f64, y_px: f64, flux_dn: f64, sigma_px: f64) {
    if width == 0 || !(x_px.is_finite() && y_px.is_finite() && flux_dn.is_finite()) {
        return;
    }
    if !(sigma_px > 0.05 && sigma_px < 4.0) {
        return;
    }
    let height = img.len() / width;
    let reach = (4.0 * sigma_px).ceil().min(15.0);
    let (i0, i1) = ((x_px - reach).floor().max(0.0), (x_px + reach).ceil().min(width as f64));
    let (j0, j1) = ((y_px - reach).floor().max(0.0), (y_px + reach).ceil().min(height as f64));
    if i0 >= i1 || j0 >= j1 {
        return;
    }
    let norm = flux_dn / (2.0 * std::f64::consts::PI * sigma_px * sigma_px);
    for j in j0 as usize..j1 as usize {
        let dy = j as f64 + 0.5 - y_px;
        for i in i0 as usize..i1 as usize {
            let dx = i as f64 + 0.5 - x_px;
            img[j * width + i] += norm * (-(dx * dx + dy * dy) / (2.0 * sigma_px * sigma_px)).exp();
        }
    }
}

/// Rounds and clamps a DN value to `u16` (NaN becomes 0).
pub fn to_u16(v: f64) -> u16 {
    if v.is_nan() { 0 } else { v.round().clamp(0.0, 65535.0) as u16 }
}
