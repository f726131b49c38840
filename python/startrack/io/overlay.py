"""Overlay PNGs: an image, contrast-stretched, with marks drawn on its own pixel grid.

One writer for every overlay (``startrack detect --overlay``, ``startrack solve --overlay``). The PNG has exactly
the image's size, one PNG pixel per image pixel, so a mark at ``(x, y)`` (pixels, ``x`` = column, ``y`` = row,
top-left pixel centre at (0.5, 0.5)) is drawn where that point of the image is. Drawing uses Pillow (no plotting
library layout can move or rescale the image).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

#: RGB colours of the marks.
GREEN = (0, 255, 0)
ORANGE = (255, 150, 0)
RED = (255, 40, 40)
WHITE = (255, 255, 255)


def stretch_to_u8(pixels: npt.ArrayLike) -> npt.NDArray[np.uint8]:
    """Grey image -> uint8 for display: percentiles 1 and 99.7 map to 0 and 255, with a square-root stretch.

    ``pixels`` shape (H, W) (or (H, W, C), averaged over channels); NaN shows as black.
    """
    a = np.asarray(pixels, dtype=np.float64)
    if a.ndim == 3:
        a = a.mean(axis=2)
    finite = a[np.isfinite(a)]
    if finite.size == 0:
        return np.zeros(a.shape, dtype=np.uint8)
    lo, hi = np.percentile(finite, [1.0, 99.7])
    if hi <= lo:
        hi = lo + 1.0
    t = np.clip((np.nan_to_num(a, nan=lo) - lo) / (hi - lo), 0.0, 1.0)
    return (np.sqrt(t) * 255.0 + 0.5).astype(np.uint8)


@dataclass
class Marks:
    """What an overlay draws. Positions in pixels (``x`` = column, ``y`` = row); radii in pixels."""

    #: ``(x, y, radius_px, rgb)`` circles.
    circles: list[tuple[float, float, float, tuple[int, int, int]]] = field(default_factory=list)
    #: ``(x, y, rgb)`` crosses (4 px arms).
    crosses: list[tuple[float, float, tuple[int, int, int]]] = field(default_factory=list)
    #: ``(x, y, text, rgb)`` labels, drawn with their top-left corner at ``(x, y)``.
    labels: list[tuple[float, float, str, tuple[int, int, int]]] = field(default_factory=list)
    #: A line of text at the top centre of the image.
    title: str | None = None

    def add_circles(self, xy_px: npt.ArrayLike, radius_px: npt.ArrayLike, rgb: tuple[int, int, int]) -> None:
        """Adds one circle per row of ``xy_px`` (shape (N, 2)); ``radius_px`` a scalar or (N,)."""
        xy = np.asarray(xy_px, dtype=np.float64).reshape(-1, 2)
        r = np.broadcast_to(np.asarray(radius_px, dtype=np.float64), (len(xy),))
        self.circles.extend((float(x), float(y), float(rr), rgb) for (x, y), rr in zip(xy, r, strict=True))


def write_overlay_png(path: str | os.PathLike[str], pixels: npt.ArrayLike, marks: Marks) -> None:
    """Writes ``pixels`` (shape (H, W), stretched by :func:`stretch_to_u8`) with ``marks`` as an RGB PNG of size
    W x H. The caller decides about an existing file (this writes over it)."""
    from PIL import Image, ImageDraw, ImageFont

    im = Image.fromarray(stretch_to_u8(pixels), mode="L").convert("RGB")
    draw = ImageDraw.Draw(im)
    # Pillow puts pixel (i, j)'s centre at integer (i, j); ours is at (i + 0.5, j + 0.5).
    o = 0.5
    for x, y, r, rgb in marks.circles:
        draw.ellipse((x - o - r, y - o - r, x - o + r, y - o + r), outline=rgb, width=1)
    for x, y, rgb in marks.crosses:
        a = 4.0
        draw.line((x - o - a, y - o - a, x - o + a, y - o + a), fill=rgb, width=1)
        draw.line((x - o - a, y - o + a, x - o + a, y - o - a), fill=rgb, width=1)
    font = ImageFont.load_default()
    for x, y, text, rgb in marks.labels:
        draw.text((x - o, y - o), text, fill=rgb, font=font)
    if marks.title:
        w = draw.textlength(marks.title, font=font)
        draw.text(((im.width - w) / 2, 4), marks.title, fill=WHITE, font=font)
    im.save(os.fspath(path), format="PNG")
