"""Overlay PNGs people read: an image, stretched for the eye, with marks, a legend and a boxed title.

One writer for every overlay (``startrack detect --overlay``, ``startrack solve --overlay``). Marks are given in
the image's pixels (``x`` = column, ``y`` = row, top-left pixel centre at (0.5, 0.5)) and drawn where that point
of the image is, at the display scale:

- **Stretch**: ``astropy.visualization`` (an asymmetric percentile interval, 40 to 99.9 %: the
  sky's noise mostly dark, then an asinh stretch), so faint stars show and bright ones do not bloom; NaN shows as black.
- **Size**: the longer side is brought into [:data:`MIN_SIDE_PX`, :data:`MAX_SIDE_PX`] by an integer factor:
  large frames are block-averaged down (the PNG, and the memory of the drawing, stay bounded whatever the frame),
  small ones are enlarged by pixel repetition so labels fit.
- **Legend** (bottom left, boxed): one line per kind of mark, with its symbol, colour and count; a kind drawn only
  in part (a cap) says how many are not drawn. **Title** (top left, boxed).

Drawing uses Pillow (no plotting library layout can move or rescale the image).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

#: RGB colours of the marks.
GREEN = (60, 255, 60)
ORANGE = (255, 150, 0)
RED = (255, 40, 40)
CYAN = (0, 210, 255)
WHITE = (255, 255, 255)

#: The displayed image's longer side is brought within these bounds by an integer factor, pixels.
MAX_SIDE_PX = 2048
MIN_SIDE_PX = 900

#: Percentiles of the display interval, and the asinh stretch's softening (astropy's ``a``).
STRETCH_PERCENTILES = (40.0, 99.9)
ASINH_A = 0.1

Rgb = tuple[int, int, int]


def stretch_to_u8(pixels: npt.ArrayLike) -> npt.NDArray[np.uint8]:
    """Grey image -> uint8 for display: the :data:`STRETCH_PERCENTILES` interval, then an asinh stretch
    (``astropy.visualization``). ``pixels`` shape (H, W) (or (H, W, C), averaged over channels); NaN is black."""
    from astropy.visualization import AsinhStretch, AsymmetricPercentileInterval

    a = np.asarray(pixels, dtype=np.float64)
    if a.ndim == 3:
        a = a.mean(axis=2)
    finite = np.isfinite(a)
    if not finite.any():
        return np.zeros(a.shape, dtype=np.uint8)
    lo, hi = AsymmetricPercentileInterval(*STRETCH_PERCENTILES).get_limits(a[finite])
    if not hi > lo:
        hi = lo + 1.0
    t = np.clip((np.where(finite, a, lo) - lo) / (hi - lo), 0.0, 1.0)
    return (AsinhStretch(a=ASINH_A)(t, clip=True) * 255.0 + 0.5).astype(np.uint8)


def display_factor(width_px: int, height_px: int) -> tuple[int, int]:
    """``(down, up)``: the integer block-average factor and the integer enlargement that bring the longer side
    within [:data:`MIN_SIDE_PX`, :data:`MAX_SIDE_PX`] (one of them is 1)."""
    side = max(width_px, height_px, 1)
    if side > MAX_SIDE_PX:
        return math.ceil(side / MAX_SIDE_PX), 1
    return 1, max(1, min(math.ceil(MIN_SIDE_PX / side), MAX_SIDE_PX // side))


def _downsample(a: npt.NDArray[np.float64], k: int) -> npt.NDArray[np.float64]:
    """Block means of ``k x k`` pixels (the last partial blocks dropped); NaN-aware."""
    if k == 1:
        return a
    h, w = (a.shape[0] // k) * k, (a.shape[1] // k) * k
    blocks = a[:h, :w].reshape(h // k, k, w // k, k)
    with np.errstate(invalid="ignore"):
        return np.nanmean(blocks, axis=(1, 3)) if np.isnan(blocks).any() else blocks.mean(axis=(1, 3))


@dataclass
class Marks:
    """What an overlay draws. Positions in the image's pixels (``x`` = column, ``y`` = row); radii in display
    pixels."""

    #: ``(x, y, radius_px, rgb)`` circles.
    circles: list[tuple[float, float, float, Rgb]] = field(default_factory=list)
    #: ``(x, y, half_side_px, rgb)`` squares.
    squares: list[tuple[float, float, float, Rgb]] = field(default_factory=list)
    #: ``(x, y, rgb)`` crosses (5 px arms).
    crosses: list[tuple[float, float, Rgb]] = field(default_factory=list)
    #: ``(x, y, text, rgb)`` labels, drawn just right of and below ``(x, y)``.
    labels: list[tuple[float, float, str, Rgb]] = field(default_factory=list)
    #: Lines of text in a box at the top left.
    title: list[str] = field(default_factory=list)
    #: ``(symbol, rgb, text)`` legend lines; symbol ``"circle"``, ``"square"``, ``"cross"`` or ``""``.
    legend: list[tuple[str, Rgb, str]] = field(default_factory=list)

    def add_circles(self, xy_px: npt.ArrayLike, radius_px: npt.ArrayLike, rgb: Rgb) -> None:
        """Adds one circle per row of ``xy_px`` (shape (N, 2)); ``radius_px`` a scalar or (N,)."""
        xy = np.asarray(xy_px, dtype=np.float64).reshape(-1, 2)
        r = np.broadcast_to(np.asarray(radius_px, dtype=np.float64), (len(xy),))
        self.circles.extend((float(x), float(y), float(rr), rgb) for (x, y), rr in zip(xy, r, strict=True))

    def add_squares(self, xy_px: npt.ArrayLike, half_side_px: float, rgb: Rgb) -> None:
        """Adds one square per row of ``xy_px`` (shape (N, 2))."""
        xy = np.asarray(xy_px, dtype=np.float64).reshape(-1, 2)
        self.squares.extend((float(x), float(y), float(half_side_px), rgb) for x, y in xy)

    def add_labels(self, xy_px: npt.ArrayLike, texts: list[str], rgb: Rgb) -> None:
        """Adds one label per row of ``xy_px`` (shape (N, 2))."""
        xy = np.asarray(xy_px, dtype=np.float64).reshape(-1, 2)
        self.labels.extend((float(x), float(y), t, rgb) for (x, y), t in zip(xy, texts, strict=True))


def _font(size: int) -> object:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: the fixed bitmap font
        return ImageFont.load_default()


def _symbol(draw: object, kind: str, x: float, y: float, r: float, rgb: Rgb) -> None:
    d = draw
    if kind == "circle":
        d.ellipse((x - r, y - r, x + r, y + r), outline=rgb, width=2)  # type: ignore[attr-defined]
    elif kind == "square":
        d.rectangle((x - r, y - r, x + r, y + r), outline=rgb, width=2)  # type: ignore[attr-defined]
    elif kind == "cross":
        d.line((x - r, y - r, x + r, y + r), fill=rgb, width=2)  # type: ignore[attr-defined]
        d.line((x - r, y + r, x + r, y - r), fill=rgb, width=2)  # type: ignore[attr-defined]


def _box(draw: object, xy: tuple[float, float], lines: list[tuple[str, Rgb, str]], font: object,
         line_px: int, anchor_bottom: bool, height: int) -> None:
    """A dark box of text lines (each with an optional symbol) at ``xy`` (top left, or bottom left)."""
    d = draw
    pad, sym = 6, line_px
    widths = [d.textlength(t, font=font) + (sym + 4 if s else 0) for s, _, t in lines]  # type: ignore[attr-defined]
    w, h = max(widths) + 2 * pad, len(lines) * line_px + 2 * pad
    x0, y0 = xy[0], (height - xy[1] - h) if anchor_bottom else xy[1]
    d.rectangle((x0, y0, x0 + w, y0 + h), fill=(0, 0, 0, 190), outline=(160, 160, 160, 255))  # type: ignore[attr-defined]
    for k, (s, rgb, text) in enumerate(lines):
        ty = y0 + pad + k * line_px
        tx = x0 + pad
        if s:
            _symbol(d, s, tx + sym / 2, ty + line_px / 2, sym / 2 - 3, rgb)
            tx += sym + 4
        d.text((tx, ty), text, fill=rgb if not s else WHITE, font=font)  # type: ignore[attr-defined]


def write_overlay_png(path: str | os.PathLike[str], pixels: npt.ArrayLike, marks: Marks) -> tuple[int, int]:
    """Writes ``pixels`` (shape (H, W); stretched by :func:`stretch_to_u8`, sized by :func:`display_factor`) with
    ``marks``, the title and the legend as an RGB PNG; returns the PNG's (width, height). The caller decides about
    an existing file (this writes over it)."""
    from PIL import Image, ImageDraw

    a = np.asarray(pixels, dtype=np.float64)
    if a.ndim == 3:
        a = a.mean(axis=2)
    h0, w0 = a.shape
    down, up = display_factor(w0, h0)
    u8 = stretch_to_u8(_downsample(a, down))
    if up > 1:
        u8 = np.repeat(np.repeat(u8, up, axis=0), up, axis=1)
    scale = up / down  # display pixels per image pixel
    im = Image.fromarray(u8, mode="L").convert("RGBA")
    layer = Image.new("RGBA", im.size, (0, 0, 0, 0))
    draw = ImageDraw.Draw(layer)
    font_px = max(12, min(22, im.width // 60))
    font = _font(font_px)

    # Our point (x, y) is at display (x * scale, y * scale): the image's top-left corner is display (0, 0).
    def at(x: float, y: float) -> tuple[float, float]:
        return x * scale, y * scale

    for x, y, r, rgb in marks.circles:
        _symbol(draw, "circle", *at(x, y), r, rgb)
    for x, y, r, rgb in marks.squares:
        _symbol(draw, "square", *at(x, y), r, rgb)
    for x, y, rgb in marks.crosses:
        _symbol(draw, "cross", *at(x, y), 5.0, rgb)
    for x, y, text, rgb in marks.labels:
        dx, dy = at(x, y)
        draw.text((dx + 9, dy + 3), text, fill=rgb, font=font)
    line_px = font_px + 5
    if marks.title:
        _box(draw, (6, 6), [("", WHITE, t) for t in marks.title], font, line_px, False, im.height)
    if marks.legend:
        _box(draw, (6, 6), marks.legend, font, line_px, True, im.height)
    out = Image.alpha_composite(im, layer).convert("RGB")
    out.save(os.fspath(path), format="PNG")
    return out.width, out.height
