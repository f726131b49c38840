#!/usr/bin/env python3
"""The hostile suite of issue 12: hostile files and options thrown at every ``startrack`` command and every public
Python API entry, each result classified, the figures written to ``benches/results/hostile_suite.json``.

Usage::

    nice -n 10 .venv/bin/python scripts/hostile_suite.py            # the full suite (~15 min on 2 cores)
    .venv/bin/python scripts/hostile_suite.py --quick               # the CI slice (~40 CLI runs, ~40 API cases)
    .venv/bin/python scripts/hostile_suite.py --only cli --match track   # a subset (ids containing "track")
    .venv/bin/python scripts/hostile_suite.py --list                # the case ids and categories, nothing run

Everything is generated from ``--seed`` (default 12) into a temporary folder (``--keep DIR`` keeps it there), so a
run is reproducible; docs/hostile-suite.md says what it covers and the figures of the last run.

Command line: each run is its own subprocess (``startrack ...`` from the running interpreter's folder), one at a
time, killed after 60 s; its peak RSS is that child's ``ru_maxrss`` from ``os.wait4``. Classes: ``ok`` (status 0),
``clean_error`` (status != 0 with a message and no traceback), ``traceback``, ``panic`` (a Rust panic),
``signal`` (killed by a signal: an abort, a segfault), ``hang`` (> 60 s), ``rss`` (peak RSS > 2 GB),
``overwritten`` (a file that existed before the run changed without ``--overwrite``), ``unclear_error`` (status
!= 0 without a message, or status 2 without ``error:``), ``accepted`` (an input that must be refused ran with
status 0) and ``refused`` (a valid baseline that must run did not).

Python API: the cases run in worker subprocesses, in batches; a worker that dies (an abort) or stalls for 60 s on a
case is killed, the case classified (``signal``, ``hang``), and the batch resumes after it. Classes: ``ok``,
``typed`` (a :class:`startrack.errors.StartrackError` whose message names what was wrong: the argument, field or
file), ``os_error`` (an ``OSError`` naming the path: ``docs/errors.md`` says file-system problems surface as
``OSError``), ``typed_unnamed`` (typed, but the message names none of the expected words), ``untyped`` (any other
exception), ``accepted``, ``signal``, ``hang``, ``rss``.

Clean classes: ``ok``, ``clean_error``, ``typed``, ``os_error``; every other class is listed with its command (or
call), its output's first lines and its exception.
"""

from __future__ import annotations

import argparse
import datetime
import gzip
import hashlib
import json
import math
import os
import pickle
import random
import resource
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
import zlib
from collections import Counter, defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benches" / "results" / "hostile_suite.json"

TIMEOUT_S = 60.0
RSS_LIMIT_KB = 2 * 1024 * 1024  # 2 GB
#: Address-space cap of every child (a guard for the shared machine, well above the 2 GB that is a finding).
AS_LIMIT_BYTES = 8 << 30
#: As root, ``chmod 000`` stops nothing: the cases about unreadable files run without root's file capabilities.
DROP_FILE_CAPS = ["setpriv", "--bounding-set", "-dac_override,-dac_read_search", "--"]

CLEAN_CLI = ("ok", "clean_error")
CLEAN_API = ("ok", "typed", "os_error")
FATAL = ("traceback", "panic", "signal", "hang", "rss", "overwritten", "untyped")

NAN, INF = float("nan"), float("inf")
#: Other names a message may use for an argument (the core's name for what the Python layer calls otherwise).
ALIASES = {"fov_deg": ("fov_estimate_deg",), "fov_max_error_deg": ("fov_max_error",),
           "prior_q_xyzw": ("prior", "q_xyzw", "quaternion"), "cam_from_icrs_xyzw": ("q_xyzw",),
           "max_sigma_cross_arcsec": ("max_sigma_cross",), "max_sigma_roll_arcsec": ("max_sigma_roll",),
           "initial_rate_sigma_deg_s": ("initial_rate_sigma",), "width_px": ("image size",),
           "height_px": ("image size",), "max_centroids": ("max_stars",)}


# ==== hostile files ===============================================================================================

def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def png_bytes(width: int, height: int, *, row: bytes | None = None, bit_depth: int = 8, colour: int = 0,
              rows: int | None = None) -> bytes:
    """A PNG of ``width x height`` whose every row is ``row`` (default zeros), compressed as a stream so a
    100-Mpx file costs kilobytes to write; ``rows`` limits the rows actually stored (a header claiming more)."""
    channels = {0: 1, 2: 3, 4: 2, 6: 4}[colour]
    row_len = (width * channels * bit_depth + 7) // 8
    line = b"\x00" + (row if row is not None else bytes(row_len))
    comp = zlib.compressobj(9)
    parts = []
    stored = height if rows is None else rows
    block = line * max(1, min(stored, (1 << 22) // max(len(line), 1)))
    n_lines_block = len(block) // len(line)
    done = 0
    while done < stored:
        k = min(n_lines_block, stored - done)
        parts.append(comp.compress(block[: k * len(line)]))
        done += k
    parts.append(comp.flush())
    ihdr = struct.pack(">IIBBBBB", width, height, bit_depth, colour, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", ihdr) + _png_chunk(b"IDAT", b"".join(parts)) + \
        _png_chunk(b"IEND", b"")


def fits_header_bytes(cards: list[str]) -> bytes:
    text = "".join(f"{c:<80.80}" for c in [*cards, "END"]).encode("ascii", "replace")
    return text + b" " * (-len(text) % 2880)


def tiff_header_bytes(width: int, height: int) -> bytes:
    """A little-endian baseline TIFF IFD claiming ``width x height`` 8-bit grey pixels, with almost no data."""
    entries = [(256, 4, 1, width), (257, 4, 1, height), (258, 3, 1, 8), (259, 3, 1, 1), (262, 3, 1, 1),
               (273, 4, 1, 8 + 2 + 12 * 9 + 4), (277, 3, 1, 1), (278, 4, 1, height), (279, 4, 1, 16)]
    ifd = struct.pack("<H", len(entries)) + b"".join(struct.pack("<HHII", *e) for e in entries) + b"\0\0\0\0"
    return b"II*\0" + struct.pack("<I", 8) + ifd + bytes(16)


def jpeg_header_bytes(width: int, height: int) -> bytes:
    """SOI + a baseline SOF0 claiming ``width x height`` (grey) + a truncated scan."""
    sof = b"\xff\xc0" + struct.pack(">HBHHB", 11, 8, height, width, 1) + b"\x01\x11\x00"
    return b"\xff\xd8" + sof + b"\xff\xda\x00\x08\x01\x01\x00\x00\x3f\x00" + bytes(64) + b"\xff\xd9"


def bmp_header_bytes(width: int, height: int) -> bytes:
    info = struct.pack("<IiiHHIIiiII", 40, width, height, 1, 8, 0, 0, 2835, 2835, 0, 0)
    return b"BM" + struct.pack("<IHHI", 14 + 40 + 1024 + 16, 0, 0, 14 + 40 + 1024) + info + bytes(1024 + 16)


def npy_header_bytes(descr: str, shape: tuple[int, ...], fortran: bool = False, data: bytes = b"") -> bytes:
    hdr = repr({"descr": descr, "fortran_order": fortran, "shape": shape}).encode("latin1")
    hdr += b" " * (-(len(hdr) + 11) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(hdr)) + hdr + data


@dataclass
class Files:
    """The generated hostile inputs: ``paths[name]`` and the groups the cases iterate over."""

    root: Path
    paths: dict[str, Path] = field(default_factory=dict)
    images: list[str] = field(default_factory=list)  # image-like inputs of detect / solve / load_image
    csvs: list[str] = field(default_factory=list)
    tomls: list[str] = field(default_factory=list)
    npys: list[str] = field(default_factory=list)
    track_dirs: list[str] = field(default_factory=list)
    catalogs: list[str] = field(default_factory=list)
    heavy: set[str] = field(default_factory=set)  # big to make and to read: the full suite only

    def add(self, name: str, data: bytes | None, group: str | None, *, rel: str | None = None,
            heavy: bool = False) -> Path:
        p = self.root / (rel if rel is not None else name)
        p.parent.mkdir(parents=True, exist_ok=True)
        if data is not None:
            p.write_bytes(data)
        self.paths[name] = p
        if group is not None:
            getattr(self, group).append(name)
        if heavy:
            self.heavy.add(name)
        return p

    def __getitem__(self, name: str) -> str:
        return os.fspath(self.paths[name])


def _mutate(rng: random.Random, data: bytes, n: int) -> bytes:
    b = bytearray(data)
    for _ in range(n):
        b[rng.randrange(len(b))] = rng.randrange(256)
    return bytes(b)


def make_files(root: Path, seed: int, heavy: bool) -> Files:
    """Writes every hostile input under ``root`` (deterministic for a seed)."""
    import numpy as np
    from astropy.io import fits
    from PIL import Image

    import startrack
    from startrack.io.frame_files import write_image

    rng = random.Random(seed)
    nprng = np.random.default_rng(seed)
    f = Files(root / "in")
    f.root.mkdir(parents=True)

    # A small synthetic frame with stars, and its encodings.
    frame = np.full((48, 64), 200, dtype=np.uint16)
    yy, xx = np.mgrid[0:48, 0:64]
    for x0, y0, a in ((10.3, 12.7, 3000), (40.5, 30.2, 8000), (55.1, 8.8, 1500), (25.0, 40.0, 5000)):
        frame += (a * np.exp(-((xx - x0) ** 2 + (yy - y0) ** 2) / 2.0)).astype(np.uint16)
    frame = (frame + nprng.poisson(5, frame.shape)).astype(np.uint16)
    f8 = (frame // 40).clip(0, 255).astype(np.uint8)

    def enc(img: Any, fmt: str, **kw: Any) -> bytes:
        import io

        buf = io.BytesIO()
        img.save(buf, format=fmt, **kw)
        return buf.getvalue()

    def fits_of(a: Any, **hdr: Any) -> bytes:
        import io

        h = fits.PrimaryHDU(data=a)
        for k, v in hdr.items():
            h.header[k] = v
        buf = io.BytesIO()
        h.writeto(buf)
        return buf.getvalue()

    valid = {
        "png": enc(Image.fromarray(f8), "PNG"),
        "jpg": enc(Image.fromarray(f8), "JPEG", quality=95),
        "tif": enc(Image.fromarray(f8), "TIFF"),
        "bmp": enc(Image.fromarray(f8), "BMP"),
        "fits": fits_of(frame),
        "fits.gz": gzip.compress(fits_of(frame), mtime=0),
    }
    for ext, data in valid.items():
        f.add(f"valid.{ext}", data, "images")
    # Pixel layouts.
    rgba = np.dstack([f8, f8, f8, np.full_like(f8, 255)])
    layouts: dict[str, bytes] = {
        "png16.png": (lambda a: enc(Image.frombytes("I;16", (a.shape[1], a.shape[0]), a.astype("<u2").tobytes()),
                                    "PNG"))(frame),
        "tif16.tif": (lambda a: enc(Image.frombytes("I;16", (a.shape[1], a.shape[0]), a.astype("<u2").tobytes()),
                                    "TIFF"))(frame),
        "tif_float32.tif": enc(Image.fromarray(frame.astype(np.float32)), "TIFF"),
        "tif_float_nan.tif": enc(Image.fromarray(np.full((8, 8), np.nan, np.float32)), "TIFF"),
        "tif_int32.tif": enc(Image.fromarray(frame.astype(np.int32) - 10000), "TIFF"),
        "rgba.png": enc(Image.fromarray(rgba, "RGBA"), "PNG"),
        "rgb.png": enc(Image.fromarray(rgba[..., :3], "RGB"), "PNG"),
        "la.png": enc(Image.fromarray(f8).convert("LA"), "PNG"),
        "palette.png": enc(Image.fromarray(f8).convert("P"), "PNG"),
        "bilevel.png": enc(Image.fromarray(f8 > 10), "PNG"),
        "rgb.jpg": enc(Image.fromarray(rgba[..., :3], "RGB"), "JPEG"),
        "cmyk.jpg": enc(Image.fromarray(rgba, "RGBA").convert("CMYK"), "JPEG"),
        "rgb.tif": enc(Image.fromarray(rgba[..., :3], "RGB"), "TIFF"),
        "cmyk.tif": enc(Image.fromarray(rgba, "RGBA").convert("CMYK"), "TIFF"),
        "one_px.png": enc(Image.fromarray(np.zeros((1, 1), np.uint8)), "PNG"),
        "one_px.jpg": enc(Image.fromarray(np.zeros((1, 1), np.uint8)), "JPEG"),
        "one_px.tif": enc(Image.fromarray(np.zeros((1, 1), np.uint8)), "TIFF"),
        "one_px.fits": fits_of(np.zeros((1, 1), np.uint16)),
        "one_row.png": enc(Image.fromarray(np.zeros((1, 5000), np.uint8)), "PNG"),
        "saturated.png": enc(Image.fromarray(np.full((64, 64), 255, np.uint8)), "PNG"),
        "black.png": enc(Image.fromarray(np.zeros((64, 64), np.uint8)), "PNG"),
        "noise.png": enc(Image.fromarray(nprng.integers(0, 256, (256, 256), dtype=np.uint8)), "PNG"),
        "fits_f64_nan.fits": fits_of(np.where(frame > 1000, np.nan, frame).astype(np.float64)),
        "fits_all_nan.fits": fits_of(np.full((32, 32), np.nan)),
        "fits_inf.fits": fits_of(np.where(frame > 1000, np.inf, -np.inf)),
        "fits_i32_neg.fits": fits_of(frame.astype(np.int32) - 100000),
        "fits_i64.fits": fits_of(frame.astype(np.int64) * 2**40),
        "fits_u8.fits": fits_of(f8),
        "fits_f32_huge.fits": fits_of(np.full((32, 32), 3e38, np.float32)),
        "fits_cube3.fits": fits_of(np.stack([frame] * 3)),
        "fits_cube5.fits": fits_of(np.stack([frame] * 5)),
        "fits_4d.fits": fits_of(frame.reshape(1, 1, 48, 64)),
        "fits_1d.fits": fits_of(frame.ravel()),
        "fits_bscale.fits": fits_of(frame.astype(np.int16), BSCALE=1e300, BZERO=-1e300),
        "fits_empty_primary.fits": fits_header_bytes(["SIMPLE  = T", "BITPIX  = 8", "NAXIS   = 0"]),
        "fits_zero_axis.fits": fits_header_bytes(["SIMPLE  = T", "BITPIX  = 16", "NAXIS   = 2", "NAXIS1  = 0",
                                                  "NAXIS2  = 10"]),
        "fits_bitpix_bad.fits": fits_header_bytes(["SIMPLE  = T", "BITPIX  = 12", "NAXIS   = 2", "NAXIS1  = 4",
                                                   "NAXIS2  = 4"]) + bytes(2880),
        "fits_neg_axis.fits": fits_header_bytes(["SIMPLE  = T", "BITPIX  = 16", "NAXIS   = 2", "NAXIS1  = -4",
                                                 "NAXIS2  = 4"]) + bytes(2880),
        "fits_naxis_huge.fits": fits_header_bytes(["SIMPLE  = T", "BITPIX  = 16", "NAXIS   = 2147483647"]),
        "fits_no_end.fits": ("".join(f"{c:<80}" for c in ["SIMPLE  = T", "BITPIX  = 16", "NAXIS   = 2",
                                                          "NAXIS1  = 4", "NAXIS2  = 4"])).encode() * 40,
    }
    for name, data in layouts.items():
        f.add(name, data, "images")
    # Per format: empty, truncated, random bytes, mutated, a header claiming > 100 Mpx (a decompression bomb).
    bombs = {
        "png": png_bytes(100_000, 100_000, rows=2),
        "jpg": jpeg_header_bytes(65_000, 65_000),
        "tif": tiff_header_bytes(100_000, 100_000),
        "bmp": bmp_header_bytes(50_000, 50_000),
        "fits": fits_header_bytes(["SIMPLE  = T", "BITPIX  = 16", "NAXIS   = 2", "NAXIS1  = 100000",
                                   "NAXIS2  = 100000"]),
        "fits.gz": gzip.compress(fits_header_bytes(["SIMPLE  = T", "BITPIX  = -64", "NAXIS   = 3",
                                                    "NAXIS1  = 100000", "NAXIS2  = 100000", "NAXIS3  = 3"]),
                                 mtime=0),
    }
    for ext, data in valid.items():
        f.add(f"empty.{ext}", b"", "images")
        f.add(f"trunc_half.{ext}", data[: len(data) // 2], "images")
        f.add(f"trunc_16.{ext}", data[:16], "images")
        f.add(f"random.{ext}", rng.randbytes(1024), "images")
        f.add(f"mutated.{ext}", _mutate(rng, data, 12), "images")
        f.add(f"bomb_header.{ext}", bombs[ext], "images")
    # Real bombs (all pixels present, tiny files): 110 Mpx is refused from the header, 90 Mpx decodes (memory).
    f.add("bomb_110mpx.png", png_bytes(11_000, 10_000), "images")
    f.add("bomb_179mpx.png", png_bytes(13_400, 13_400), "images")
    if heavy:
        f.add("bomb_90mpx.png", png_bytes(9_500, 9_500), "images", heavy=True)
        hdr = fits_header_bytes(["SIMPLE  = T", "BITPIX  = -64", "NAXIS   = 2", "NAXIS1  = 8000", "NAXIS2  = 8000"])
        comp = zlib.compressobj(1, zlib.DEFLATED, 31)
        chunk = bytes(1 << 24)
        body = [comp.compress(hdr)] + [comp.compress(chunk) for _ in range(8000 * 8000 * 8 // len(chunk))]
        f.add("bomb_64mpx_f64.fits.gz", b"".join(body) + comp.flush(), "images", heavy=True)
    # Names and file-system objects.
    for name in ("étoile ✓ 星.png", "with space/a b c.png", "-dash.png", "new\nline.png", "emoji 🌟.fits",
                 "UPPER.PNG", "x" * 240 + ".png", "tab\tname.png"):
        data = valid["fits"] if name.endswith(".fits") else valid["png"]
        f.add(f"name:{name}", data, "images", rel=f"names/{name}")
    f.add("misnamed_fits_as.png", valid["fits"], "images")
    f.add("misnamed_png_as.fits", valid["png"], "images")
    f.add("no_suffix", valid["png"], "images")
    f.add("unsupported.pgm", b"P5\n64 48\n255\n" + f8.tobytes(), "images")
    f.add("unsupported.gif", enc(Image.fromarray(f8), "GIF"), "images")
    f.add("unsupported.webp", rng.randbytes(100), "images")
    d = f.add("dir.png", None, "images")
    d.mkdir()
    f.add("missing.png", None, "images")
    loop = f.add("loop.png", None, "images")
    os.symlink(loop.name, loop)
    dang = f.add("dangling.png", None, "images")
    os.symlink("nowhere.png", dang)
    fifo = f.add("fifo.png", None, "images")
    os.mkfifo(fifo)
    f.paths["dev_null.png"] = Path("/dev/null")
    f.images.append("dev_null.png")
    unread = f.add("unreadable.png", valid["png"], "images")
    unread.chmod(0)
    locked = f.add("locked_dir/inside.png", valid["png"], "images")
    locked.parent.chmod(0)
    f.paths["unsupported_dir"] = f.root / "unsupported_dir"
    (f.root / "unsupported_dir").mkdir()
    (f.root / "unsupported_dir" / "a.txt").write_text("x")

    # The real frames: the shipped sample and simulated default-camera frames (the baselines that must run).
    sample = Path(startrack.__file__).parent / "data" / "sample" / "orion2.jpg"
    f.add("sample.jpg", sample.read_bytes(), None)
    from startrack.camera import default_camera
    from startrack.simulate import FrameSimulator

    fs = FrameSimulator(default_camera(), cosmic_rays=False)
    q0 = startrack.quaternion_from_pointing(83.8, -5.4, 0.0)
    sims = []
    for k in range(3):
        q = startrack.quaternion_from_pointing(83.8 + 0.001 * k, -5.4, 0.0)
        sims.append(fs.render(q if k else q0, seed=k).image)
    write_image(sims[0], f.add("sim.fits", None, None))
    write_image(sims[0], f.add("sim.png", None, None))

    # Centroid lists.
    cat = startrack.load_catalog()
    field_ = cat.stars_in_field(default_camera().camera, q0)
    rows = "".join(f"{x:.4f},{y:.4f},{1000.0 / (1 + k)}\n" for k, (x, y) in enumerate(field_.pixel_xy[:40]))
    good = "x_px,y_px,flux_dn\n" + rows
    csvs: dict[str, bytes] = {
        "valid.csv": good.encode(),
        "latin1.csv": ("# café é\n" + good).encode("latin-1"),
        "utf16.csv": good.encode("utf-16"),
        "utf8_bom.csv": good.encode("utf-8-sig"),
        "binary.csv": rng.randbytes(2048),
        "empty.csv": b"",
        "header_only.csv": b"x_px,y_px\n",
        "comments_only.csv": b"# nothing\n# here\n",
        "wrong_columns.csv": b"a,b,c\n1,2,3\n",
        "no_header.csv": rows.encode(),
        "repeated_column.csv": b"x_px,x_px,y_px\n1,2,3\n",
        "ragged.csv": b"x_px,y_px,flux_dn\n1,2\n3,4,5,6\n",
        "text_values.csv": b"x_px,y_px\nabc,def\n",
        "nan.csv": b"x_px,y_px\n" + b"nan,nan\n" * 10,
        "inf.csv": b"x_px,y_px\n" + b"inf,-inf\n" * 10,
        "huge_values.csv": b"x_px,y_px\n" + b"1e308,-1e308\n" * 10,
        "negative.csv": b"x_px,y_px,flux_dn\n" + b"-5,-7,1\n" * 10,
        "sigma_nan.csv": ("x_px,y_px,sigma_px\n" + "".join(f"{x:.3f},{y:.3f},nan\n" for x, y in
                                                           field_.pixel_xy[:20])).encode(),
        "sigma_negative.csv": ("x_px,y_px,sigma_px\n" + "".join(f"{x:.3f},{y:.3f},-1\n" for x, y in
                                                                field_.pixel_xy[:20])).encode(),
        "flux_nan.csv": ("x_px,y_px,flux_dn\n" + "".join(f"{x:.3f},{y:.3f},nan\n" for x, y in
                                                         field_.pixel_xy[:20])).encode(),
        "three_rows.csv": b"x_px,y_px\n1,2\n3,4\n5,6\n",
        "semicolon.csv": b"x_px;y_px\n1;2\n",
        "nul_bytes.csv": b"x_px,y_px\n1\x00,2\n",
        "quoted_newline.csv": b'x_px,y_px\n"1\n2",3\n',
        "long_line.csv": b"x_px,y_px\n" + b"1" * 5_000_000 + b",2\n",
        "unicode_header.csv": "x_px,y_px,étoile\n1,2,3\n".encode(),
    }
    for name, data in csvs.items():
        f.add(name, data, "csvs")
    big = b"x_px,y_px,flux_dn\n" + b"".join(f"{(k * 7.31) % 1024:.3f},{(k * 3.17) % 1024:.3f},{k}\n".encode()
                                             for k in range(1_000_000))
    f.add("million_rows.csv", big, "csvs")
    f.add("csv_dir.csv", None, "csvs").mkdir()
    f.add("missing.csv", None, "csvs")

    # Camera TOMLs.
    default_toml = (Path(startrack.__file__).parent / "data" / "default_camera.toml").read_text()
    base_sensor = "[sensor]\nwidth_px = 64\nheight_px = 48\npixel_pitch_um = 5.5\n"
    base_optics = "[optics]\nfocal_length_mm = 20.0\naperture_diameter_mm = 14.3\n"

    def cam(sensor: str = base_sensor, optics: str = base_optics, extra: str = "") -> bytes:
        return (sensor + "\n" + optics + "\n" + extra).encode()

    tomls: dict[str, bytes] = {
        "cam_default.toml": default_toml.encode(),
        "cam_small.toml": cam(),
        "deep_arrays.toml": (b"x = " + b"[" * 5000 + b"]" * 5000 + b"\n") + cam(),
        "deep_inline.toml": cam() + b"x = " + b"{a = " * 3000 + b"1" + b"}" * 3000 + b"\n",
        "deep_tables.toml": cam() + b"[" + b".".join([b"a"] * 5000) + b"]\nk = 1\n",
        "empty.toml": b"",
        "binary.toml": rng.randbytes(1000),
        "latin1.toml": cam(extra="[detector]\nname = \"caf\xe9\"\n".encode("latin-1").decode("latin-1")).replace(
            "café".encode(), b"caf\xe9"),
        "not_toml.toml": b"width_px: 1024\n{{{",
        "missing_sensor.toml": base_optics.encode(),
        "missing_optics.toml": base_sensor.encode(),
        "sensor_scalar.toml": b"sensor = 5\n" + base_optics.encode(),
        "missing_width.toml": cam(sensor="[sensor]\nheight_px = 48\npixel_pitch_um = 5.5\n"),
        "unknown_key.toml": cam(sensor=base_sensor + "widht_px = 3\n"),
        "width_string.toml": cam(sensor=base_sensor.replace("width_px = 64", 'width_px = "64"')),
        "width_float.toml": cam(sensor=base_sensor.replace("width_px = 64", "width_px = 64.5")),
        "width_bool.toml": cam(sensor=base_sensor.replace("width_px = 64", "width_px = true")),
        "width_array.toml": cam(sensor=base_sensor.replace("width_px = 64", "width_px = [64]")),
        "width_table.toml": cam(sensor=base_sensor.replace("width_px = 64", "width_px = {a = 1}")),
        "width_zero.toml": cam(sensor=base_sensor.replace("width_px = 64", "width_px = 0")),
        "width_negative.toml": cam(sensor=base_sensor.replace("width_px = 64", "width_px = -64")),
        "width_int64_max.toml": cam(sensor=base_sensor.replace("width_px = 64", "width_px = 9223372036854775807")),
        "width_bigint.toml": cam(sensor=base_sensor.replace("width_px = 64", "width_px = 99999999999999999999999")),
        "sensor_1e10px.toml": cam(sensor="[sensor]\nwidth_px = 100000\nheight_px = 100000\npixel_pitch_um = 5.5\n"),
        "sensor_1px.toml": cam(sensor="[sensor]\nwidth_px = 1\nheight_px = 1\npixel_pitch_um = 5.5\n"),
        "sensor_long.toml": cam(sensor="[sensor]\nwidth_px = 8\nheight_px = 10000000\npixel_pitch_um = 5.5\n"),
        "focal_nan.toml": cam(optics="[optics]\nfocal_length_px = nan\naperture_diameter_mm = 14.3\n"),
        "focal_inf.toml": cam(optics="[optics]\nfocal_length_px = inf\naperture_diameter_mm = 14.3\n"),
        "focal_zero.toml": cam(optics="[optics]\nfocal_length_px = 0.0\naperture_diameter_mm = 14.3\n"),
        "focal_negative.toml": cam(optics="[optics]\nfocal_length_px = -5.0\naperture_diameter_mm = 14.3\n"),
        "focal_tiny.toml": cam(optics="[optics]\nfocal_length_px = 1e-300\naperture_diameter_mm = 14.3\n"),
        "focal_huge.toml": cam(optics="[optics]\nfocal_length_px = 1e308\naperture_diameter_mm = 14.3\n"),
        "focal_both.toml": cam(optics=base_optics + "focal_length_px = 100.0\n"),
        "focal_neither.toml": cam(optics="[optics]\naperture_diameter_mm = 14.3\n"),
        "pitch_missing.toml": cam(sensor="[sensor]\nwidth_px = 64\nheight_px = 48\n"),
        "pitch_nan.toml": cam(sensor=base_sensor.replace("5.5", "nan")),
        "principal_strings.toml": cam(optics=base_optics + 'principal_point_px = ["a", 1]\n'),
        "principal_short.toml": cam(optics=base_optics + "principal_point_px = [1.0]\n"),
        "principal_nan.toml": cam(optics=base_optics + "principal_point_px = [nan, nan]\n"),
        "principal_far.toml": cam(optics=base_optics + "principal_point_px = [1e300, -1e300]\n"),
        "k1_huge.toml": cam(optics=base_optics + "k1 = 1e308\n"),
        "k1_nan.toml": cam(optics=base_optics + "k1 = nan\n"),
        "k1_string.toml": cam(optics=base_optics + 'k1 = "0.1"\n'),
        "tilt_90.toml": cam(optics=base_optics + "tilt_x_deg = 90.0\n"),
        "tilt_huge.toml": cam(optics=base_optics + "tilt_y_deg = 1e10\n"),
        "passband_reversed.toml": cam(optics=base_optics + "passband_nm = [800.0, 400.0]\n"),
        "passband_nan.toml": cam(optics=base_optics + "passband_nm = [nan, 1.0]\n"),
        "passband_three.toml": cam(optics=base_optics + "passband_nm = [1.0, 2.0, 3.0]\n"),
        "transmission_2.toml": cam(optics=base_optics + "transmission = 2.0\n"),
        "aperture_zero.toml": cam(optics="[optics]\nfocal_length_mm = 20.0\naperture_diameter_mm = 0.0\n"),
        "aperture_missing.toml": cam(optics="[optics]\nfocal_length_mm = 20.0\n"),
        "gain_string.toml": cam(extra='[detector]\ngain_e_per_dn = "x"\n'),
        "gain_negative.toml": cam(extra="[detector]\ngain_e_per_dn = -1.0\n"),
        "gain_nan.toml": cam(extra="[detector]\ngain_e_per_dn = nan\n"),
        "gain_zero.toml": cam(extra="[detector]\ngain_e_per_dn = 0\n"),
        "adc_bits_100.toml": cam(extra="[detector]\nadc_bits = 100\n"),
        "adc_bits_bigint.toml": cam(extra="[detector]\nadc_bits = 9223372036854775807\n"),
        "adc_bits_float.toml": cam(extra="[detector]\nadc_bits = 12.5\n"),
        "full_well_huge.toml": cam(extra="[detector]\nfull_well_e = 1e300\n"),
        "read_noise_inf.toml": cam(extra="[detector]\nread_noise_e = inf\n"),
        "hot_fraction_2.toml": cam(extra="[detector]\nhot_pixel_fraction = 2.0\n"),
        "cosmic_hits_huge.toml": cam(extra="[detector]\ncosmic_hits_per_frame = 1e12\n"),
        "psf_sigma_zero.toml": cam(extra="[detector]\npsf_sigma_px = 0.0\n"),
        "psf_sigma_huge.toml": cam(extra="[detector]\npsf_sigma_px = 1e6\n"),
        "qe_missing.toml": cam(extra='[detector]\nqe_table = "no_such_qe.csv"\n'),
        "qe_passwd.toml": cam(extra='[detector]\nqe_table = "/etc/passwd"\n'),
        "qe_number.toml": cam(extra="[detector]\nqe_table = 5\n"),
        "detector_unknown.toml": cam(extra="[detector]\ngian_e_per_dn = 4.0\n"),
        "detector_scalar.toml": cam(extra="detector = 3\n"),
        "exposure_zero.toml": cam(extra="[exposure]\nexposure_s = 0.0\n"),
        "exposure_nan.toml": cam(extra="[exposure]\nexposure_s = nan\n"),
        "exposure_huge.toml": cam(extra="[exposure]\nexposure_s = 1e30\n"),
        "design_ksigma_string.toml": cam(extra='[design]\nk_sigma = "x"\n'),
        "flux_standard_bad.toml": cam(extra='[design]\nflux_standard = "vega?"\n'),
        "unicode.toml": cam(extra='["détecteur ✓"]\n"名前" = "星 🌟"\n'),
        "huge_comments.toml": cam() + b"# " + b"x" * 100 + b"\n" * 1 + (b"# padding line\n" * 300_000),
        "huge_array.toml": cam() + b"[notes]\nv = [" + b"1," * 1_000_000 + b"]\n",
        "duplicate_key.toml": cam(sensor=base_sensor + "width_px = 128\n"),
    }
    for name, data in tomls.items():
        f.add(name, data, "tomls")
    f.add("toml_dir.toml", None, "tomls").mkdir()
    f.add("missing.toml", None, "tomls")

    # .npy frames, and track folders: a good frame, then the hostile one.
    good_npy = f.add("good_frame.npy", None, None)
    np.save(good_npy, sims[0])
    npys: dict[str, bytes] = {
        "garbage.npy": rng.randbytes(600),
        "empty.npy": b"",
        "pickle.npy": pickle.dumps({"a": 1}),
        "object.npy": b"",  # filled below
        "header_huge.npy": npy_header_bytes("<u2", (100_000, 100_000), data=bytes(64)),
        "header_overflow.npy": npy_header_bytes("<u2", (2**62, 2**62), data=bytes(64)),
        "header_negative.npy": npy_header_bytes("<u2", (-5, 10)),
        "header_bad_descr.npy": npy_header_bytes("zz9", (4, 4), data=bytes(64)),
        "header_garbage.npy": b"\x93NUMPY\x01\x00\x10\x00{'descr':__impo",
        "truncated.npy": good_npy.read_bytes()[:5000],
    }
    for name, data in npys.items():
        f.add(name, data, "npys")
    np.save(f.paths["object.npy"], np.array([[{"a": 1}, None]], dtype=object), allow_pickle=True)
    arrays = {
        "three_d.npy": np.zeros((3, 32, 32), np.uint16),
        "zero_size.npy": np.zeros((0, 1024), np.uint16),
        "fortran.npy": np.asfortranarray(sims[1]),
        "structured.npy": np.zeros((8, 8), dtype=[("a", "<u2"), ("b", "<f4")]),
        "complex.npy": np.zeros((1024, 1024), np.complex64),
        "bool.npy": np.zeros((1024, 1024), bool),
        "float16.npy": sims[1].astype(np.float16),
        "uint64.npy": sims[1].astype(np.uint64) * 2**50,
        "int64_negative.npy": sims[1].astype(np.int64) - 10**12,
        "nan.npy": np.full((1024, 1024), np.nan),
        "inf.npy": np.full((1024, 1024), np.inf, np.float32),
        "big_endian.npy": sims[1].astype(">u2"),
        "one_px.npy": np.zeros((1, 1), np.uint16),
        "wrong_size.npy": np.zeros((64, 64), np.uint16),
        "scalar.npy": np.array(5.0),
        "same_as_previous.npy": sims[0],
    }
    for name, a in arrays.items():
        np.save(f.add(name, None, "npys"), a)
    for name in f.npys:
        d = f.root / "track" / f"dir_{name.replace('.npy', '')}"
        d.mkdir(parents=True)
        os.link(good_npy, d / "00_good.npy")
        dst = d / f"01_{name}"
        shutil.copy(f.paths[name], dst)
        f.add(f"track:{name}", None, "track_dirs", rel=os.fspath(dst.parent.relative_to(f.root)))
    for name, frames in (("valid", sims), ("png_frames", None), ("unicode ✓ dir", sims[:2]),
                         ("mixed_formats", None), ("with_subdir_npy", sims[:2]), ("garbage_png", None)):
        d = f.root / "track" / name
        d.mkdir(parents=True)
        if frames is not None:
            for k, a in enumerate(frames):
                np.save(d / f"{k:02d}.npy", a)
        if name == "png_frames":
            for k, a in enumerate(sims):
                write_image(a, d / f"{k:02d}.png")
        if name == "mixed_formats":
            np.save(d / "00.npy", sims[0])
            write_image(sims[1], d / "01.fits")
            write_image(sims[2], d / "02.tif")
        if name == "with_subdir_npy":
            (d / "zz.npy").mkdir()
        if name == "garbage_png":
            np.save(d / "00.npy", sims[0])
            (d / "01.png").write_bytes(rng.randbytes(500))
        f.add(f"track:{name}", None, "track_dirs", rel=f"track/{name}")
    empty_dir = f.root / "track" / "empty"
    empty_dir.mkdir()
    f.add("track:empty", None, "track_dirs", rel="track/empty")
    one = f.root / "track" / "one_frame"
    one.mkdir()
    os.link(good_npy, one / "00.npy")
    f.add("track:one_frame", None, "track_dirs", rel="track/one_frame")
    f.add("track:missing", None, "track_dirs", rel="track/missing")
    f.add("track:a_file", None, "track_dirs", rel="good_frame.npy")

    # Catalog files.
    real = Path(startrack.DEFAULT_CATALOG_PATH).read_bytes()
    for name, data in (("catalog_empty.stcat", b""), ("catalog_random.stcat", rng.randbytes(4096)),
                       ("catalog_trunc.stcat", real[: len(real) // 3]), ("catalog_header.stcat", real[:64]),
                       ("catalog_mutated.stcat", _mutate(rng, real, 20)), ("catalog_is_png.stcat", valid["png"])):
        f.add(name, data, "catalogs")
    f.add("catalog_dir.stcat", None, "catalogs").mkdir()
    f.add("catalog_missing.stcat", None, "catalogs")
    f.add("hip2_garbage.dat", rng.randbytes(5000), None)
    f.add("hip2_empty.dat", b"", None)
    f.add("hip2_text.dat", b"not a catalogue\n" * 100, None)
    # Existing outputs (never to be overwritten without --overwrite) and output folders.
    (f.root / "out").mkdir()
    return f


# ==== command-line cases ==========================================================================================

@dataclass
class CliCase:
    id: str
    category: str
    argv: list[str]
    expect: str | None = None  # "error": status 0 is a finding; "ok": a baseline that must run
    guards: tuple[str, ...] = ()  # files that must not change
    pipe: bool = False  # read one byte of stdout, then close it (`| head -c1`)
    nobody: bool = False  # without the capabilities that let root read any file (so chmod 000 means something)
    heavy: bool = False


FLOAT_BAD = ("-1", "0", "nan", "inf", "-inf", "1e20", "-1e308", "abc", "")
INT_BAD = ("-1", "0", "9223372036854775808", "18446744073709551617", "1" + "0" * 30, "1.5", "abc", "")


def cli_cases(f: Files) -> list[CliCase]:
    cases: list[CliCase] = []
    out = f.root / "out"
    counter = Counter()

    def add(category: str, argv: list[str], **kw: Any) -> None:
        counter[category] += 1
        cases.append(CliCase(f"{category}-{counter[category]:03d}", category, argv, **kw))

    def fresh(name: str) -> str:
        """A new output path (unique per case)."""
        return os.fspath(out / f"{len(cases):04d}_{name}")

    def existing(name: str) -> str:
        p = out / f"{len(cases):04d}_existing_{name}"
        p.write_bytes(b"sentinel: must not be overwritten\n")
        return os.fspath(p)

    sample, sim_fits, sim_png = f["sample.jpg"], f["sim.fits"], f["sim.png"]
    solve_fast = ["--timeout-s", "1"]
    # -- baselines (each must run)
    add("baseline", ["detect", f["valid.png"]], expect="ok")
    add("baseline", ["detect", sim_fits, "--json", "--camera", "default"], expect="ok")
    add("baseline", ["solve", sample, "--fov-deg", "10"], expect="ok")
    add("baseline", ["solve", sim_fits, "--camera", "default", "--json"], expect="ok")
    add("baseline", ["solve", "--centroids", f["valid.csv"], "--camera", "default"], expect="ok")
    add("baseline", ["track", f["track:valid"]], expect="ok")
    add("baseline", ["track", "--scenario", "zenith", "--frames", "3"], expect="ok")
    add("baseline", ["simulate", "--random", "--seed", "3", "-o", fresh("sim.npy")], expect="ok")
    add("baseline", ["stars", "--ra-deg", "83.8", "--dec-deg", "-5.4"], expect="ok")
    add("baseline", ["design", "--no-catalog"], expect="ok")
    add("baseline", ["design", "--camera", "default", "--n-pointings", "200"], expect="ok")
    add("baseline", ["catalog", "info"], expect="ok")
    add("baseline", ["sample", "-o", fresh("s.jpg")], expect="ok")
    add("baseline", ["demo", "--seed", "1"])
    for cmd in ("", "detect", "solve", "track", "simulate", "stars", "design", "catalog", "catalog build",
                "catalog info", "sample", "demo"):
        add("help", [*cmd.split(), "--help"], expect="ok")
    # -- every image-like file through detect and solve (and load_image behind them)
    for name in f.images:
        p = f[name]
        heavy = name in f.heavy
        must_fail = not (name.startswith("valid") or name.startswith("name:") or name in (
            "png16.png", "tif16.tif", "tif_float32.tif", "tif_float_nan.tif", "tif_int32.tif", "rgba.png",
            "rgb.png", "la.png", "palette.png", "bilevel.png", "rgb.jpg", "cmyk.jpg", "rgb.tif", "cmyk.tif",
            "one_px.png", "one_px.jpg", "one_px.tif", "one_px.fits", "one_row.png", "saturated.png", "black.png",
            "noise.png", "fits_f64_nan.fits", "fits_all_nan.fits", "fits_inf.fits", "fits_i32_neg.fits",
            "fits_i64.fits", "fits_u8.fits", "fits_f32_huge.fits", "fits_cube3.fits", "fits_bscale.fits",
            "UPPER.PNG", "bomb_90mpx.png", "bomb_64mpx_f64.fits.gz", "mutated.png", "mutated.jpg", "mutated.tif",
            "mutated.bmp", "mutated.fits", "mutated.fits.gz", "unreadable.png", "misnamed_fits_as.png",
            "misnamed_png_as.fits", "fits_4d.fits", "fits_cube5.fits", "fits_bitpix_bad.fits"))
        expect = "error" if must_fail else None
        nobody = name in ("unreadable.png", "locked_dir/inside.png")
        arg = p if not p.startswith("-") else p
        add("image-detect", ["detect", arg], expect=expect, heavy=heavy, nobody=nobody)
        add("image-solve", ["solve", arg, *solve_fast], expect=expect, heavy=heavy, nobody=nobody)
        if name.startswith(("bomb", "valid", "mutated", "fits_inf", "noise", "one_px", "rgba")):
            add("image-overlay", ["detect", arg, "--json", "--overlay", fresh("ov.png")], expect=expect, heavy=heavy)
            add("image-overlay", ["solve", arg, *solve_fast, "--overlay", fresh("ov.png"), "--wcs", fresh("w.wcs"),
                                  "--corr", fresh("c.csv")], expect=expect, heavy=heavy)
    # -- numeric options of every command
    detect_opts = {"--max-stars": INT_BAD, "--k-sigma": FLOAT_BAD, "--local-background": INT_BAD,
                   "--psf-sigma-px": FLOAT_BAD, "--gain": FLOAT_BAD}
    for opt, values in detect_opts.items():
        for v in values:
            add("opt-detect", ["detect", f["valid.png"], f"{opt}={v}"],
                expect=None if (opt, v) in (("--local-background", "0"), ("--k-sigma", "1e20"), ("--gain", "1e20"),
                                            ("--psf-sigma-px", "1e20")) else "error")
    add("opt-detect", ["detect", f["valid.png"], "--centroid", "bogus"], expect="error")
    solve_opts = {"--fov-deg": FLOAT_BAD, "--fov-max-error-deg": FLOAT_BAD, "--timeout-s": FLOAT_BAD,
                  "--max-centroids": INT_BAD, "--jobs": INT_BAD, "--gain": FLOAT_BAD}
    for opt, values in solve_opts.items():
        for v in values:
            ok_ish = (opt, v) in (("--fov-max-error-deg", "0"), ("--timeout-s", "0"), ("--timeout-s", "1e20"),
                                  ("--fov-max-error-deg", "1e20"), ("--fov-deg", "1e20"), ("--fov-deg", "0"),
                                  ("--gain", "1e20"))
            base = ["solve", sample] + ([] if opt.startswith("--fov") else ["--fov-deg", "10"])
            if opt == "--fov-max-error-deg":
                base = ["solve", sample, "--fov-deg", "10"]
            add("opt-solve", [*base, f"{opt}={v}"], expect=None if ok_ish else "error")
    for opt in ("--width-px", "--height-px"):
        for v in INT_BAD:
            other = "--height-px" if opt == "--width-px" else "--width-px"
            add("opt-solve", ["solve", "--centroids", f["valid.csv"], "--fov-deg", "16", other, "1024", f"{opt}={v}",
                              *solve_fast], expect="error")
    add("opt-solve", ["solve", "--centroids", f["valid.csv"], "--fov-deg", "16", "--width-px", "1024",
                      "--height-px", "1024", *solve_fast], expect=None)
    add("opt-solve", ["solve", sample, "--fov-deg", "10", "--camera", "default"], expect="error")
    track_opts = {"--frames": INT_BAD, "--interval-s": FLOAT_BAD, "--gain": FLOAT_BAD}
    for opt, values in track_opts.items():
        for v in values:
            ok_ish = (opt, v) in (("--interval-s", "1e20"), ("--gain", "1e20"))
            add("opt-track", ["track", f["track:valid"], f"{opt}={v}"], expect=None if ok_ish else "error")
    scen_opts = {"--exposure-s": FLOAT_BAD, "--seed": INT_BAD, "--latitude-deg": FLOAT_BAD,
                 "--longitude-deg": FLOAT_BAD, "--pressure-hpa": FLOAT_BAD, "--temperature-c": FLOAT_BAD}
    for opt, values in scen_opts.items():
        for v in values:
            ok_ish = v in ("0", "-1") and opt in ("--seed", "--latitude-deg", "--longitude-deg", "--temperature-c",
                                                   "--pressure-hpa") or \
                (opt, v) in (("--longitude-deg", "1e20"), ("--longitude-deg", "-1e308"), ("--pressure-hpa", "1e20"),
                             ("--seed", "9223372036854775808"))
            add("opt-track", ["track", "--scenario", "zenith", "--frames", "2", f"{opt}={v}"],
                expect=None if ok_ish else "error")
    for v in ("not-a-date", "", "2026-13-45T99:00:00", "99999-01-01", "1e300", "星", "2026-03-20T06:00:00Z",
              "J2000"):
        add("opt-track", ["track", "--scenario", "mount", "--frames", "2", f"--start-utc={v}"],
            expect=None if v in ("2026-03-20T06:00:00Z", "J2000") else "error")
    for v in ("a,b,c", "1,2", "nan,0,0", "1e400,0,0", "1,2,3,4", "", ",,", "83.8,-5.4,0"):
        add("opt-track", ["track", f["track:valid"], f"--prior={v}"], expect=None if v == "83.8,-5.4,0" else "error")
        add("opt-track", ["track", "--scenario", "slew", "--frames", "2", f"--prior={v}"],
            expect=None if v == "83.8,-5.4,0" else "error")
    add("opt-track", ["track"], expect="error")
    add("opt-track", ["track", f["track:valid"], "--scenario", "zenith"], expect="error")
    add("opt-track", ["track", "--scenario", "zenith", "--camera", "default"], expect="error")
    add("opt-track", ["track", f["track:valid"], "-o", fresh("series.txt")], expect="error")
    add("opt-track", ["track", f["track:valid"], "--plot", fresh("plot.jpg")], expect="error")
    sim_opts = {"--ra-deg": FLOAT_BAD, "--dec-deg": FLOAT_BAD, "--roll-deg": FLOAT_BAD, "--seed": INT_BAD,
                "--fixed-pattern-seed": INT_BAD, "--exposure-s": FLOAT_BAD, "--mag-limit": FLOAT_BAD}
    for opt, values in sim_opts.items():
        for v in values:
            att = [] if opt in ("--ra-deg", "--dec-deg", "--roll-deg") else ["--random"]
            if opt in ("--ra-deg", "--roll-deg"):
                att = ["--dec-deg", "0"] + (["--ra-deg", "0"] if opt == "--roll-deg" else [])
            if opt == "--dec-deg":
                att = ["--ra-deg", "0"]
            ok_ish = v in ("0", "-1") and opt in ("--ra-deg", "--dec-deg", "--roll-deg", "--mag-limit") or \
                (opt, v) in (("--ra-deg", "1e20"), ("--roll-deg", "1e20"), ("--seed", "0"),
                             ("--fixed-pattern-seed", "0"), ("--mag-limit", "1e20"), ("--mag-limit", "-1e308"),
                             ("--seed", "9223372036854775808"), ("--fixed-pattern-seed", "9223372036854775808"),
                             ("--ra-deg", "-1e308"), ("--roll-deg", "-1e308"), ("--exposure-s", "1e20"))
            add("opt-simulate", ["simulate", *att, f"{opt}={v}", "-o", fresh("sim.npy")],
                expect=None if ok_ish else "error")
    for rate in (("nan", "0", "0"), ("1e300", "0", "0"), ("inf", "inf", "inf"), ("1", "2", "x"), ("1e6", "1e6", "1e6")):
        add("opt-simulate", ["simulate", "--random", "--rate-deg-s", *rate, "-o", fresh("sim.npy")],
            expect=None if rate[0] in ("1e300", "1e6") else "error")
    for o in ("sim.jpg", "sim", "sim.FITS", "sim.npy.gz"):
        add("opt-simulate", ["simulate", "--random", "-o", fresh(o)], expect=None if o == "sim.FITS" else "error")
    add("opt-simulate", ["simulate", "--random", "--ra-deg", "1", "-o", fresh("sim.npy")], expect="error")
    add("opt-simulate", ["simulate", "-o", fresh("sim.npy")], expect="error")
    add("opt-simulate", ["simulate", "--random"], expect="error")
    stars_opts = {"--ra-deg": FLOAT_BAD, "--dec-deg": FLOAT_BAD, "--roll-deg": FLOAT_BAD, "--mag-limit": FLOAT_BAD}
    for opt, values in stars_opts.items():
        for v in values:
            base = {"--ra-deg": "10", "--dec-deg": "20"}
            base.pop(opt, None)
            argv = ["stars", *[x for kv in base.items() for x in kv], f"{opt}={v}"]
            ok_ish = v in ("0", "-1") and opt != "--dec-deg" or v == "0" or \
                (opt, v) in (("--ra-deg", "1e20"), ("--roll-deg", "1e20"), ("--mag-limit", "1e20"),
                             ("--ra-deg", "-1e308"), ("--roll-deg", "-1e308"), ("--mag-limit", "-1e308"),
                             ("--dec-deg", "-1"), ("--mag-limit", "inf"), ("--mag-limit", "-inf"))
            add("opt-stars", argv, expect=None if ok_ish else "error")
    design_float = ("--fov-deg", "--focal-length-mm", "--pixel-pitch-um", "--aperture-mm", "--exposure-s",
                    "--passband-lo-nm", "--passband-hi-nm", "--transmission", "--read-noise-e",
                    "--dark-current-e-per-s", "--dsnu-e-per-s", "--psf-sigma-px", "--full-well-e", "--gain-e-per-dn",
                    "--sky-e-per-px-per-s", "--k-sigma", "--star-temperature-k", "--centroid-noise-px", "--n-stars")
    for opt in design_float:
        for v in ("-1", "nan", "inf", "1e20", "abc"):
            add("opt-design", ["design", "--no-catalog", f"{opt}={v}"], expect=None if v == "1e20" else "error")
    for opt in ("--pixels", "--pixels-y", "--adc-bits", "--n-pointings"):
        for v in ("-1", "0", "18446744073709551617", "1.5", "abc", "100000000"):
            extra = [] if opt == "--n-pointings" else ["--no-catalog"]
            add("opt-design", ["design", *extra, f"{opt}={v}"],
                expect=None if v == "100000000" and opt != "--n-pointings" else "error")
    add("opt-design", ["design", "--n-pointings=200000"], expect="ok", heavy=True)
    for v in ("vega?", "", "bessell1998"):
        add("opt-design", ["design", "--no-catalog", f"--flux-standard={v}"], expect=None if v == "bessell1998" else
            "error")
    for v in ("no_such_table", f["binary.csv"], f["valid.csv"], "/etc/passwd", f["csv_dir.csv"]):
        add("opt-design", ["design", "--no-catalog", f"--qe={v}"], expect="error")
    add("opt-design", ["design", "--no-catalog", "--catalog", f["catalog_random.stcat"]], expect="error")
    add("opt-design", ["design", "--fov-deg", "10", "--focal-length-mm", "20", "--no-catalog"], expect=None)
    for v in ("nan", "inf", "-1", "1e20", "abc", "100"):
        add("opt-catalog", ["catalog", "build", f"--mag-limit={v}", "-o", fresh("c.stcat")],
            expect=None if v in ("1e20", "100", "-1") else "error", heavy=v in ("1e20", "100"))
        add("opt-catalog", ["catalog", "build", f"--epoch={v}", "-o", fresh("c.stcat")],
            expect=None if v in ("-1", "100") else "error")
    for name in ("hip2_garbage.dat", "hip2_empty.dat", "hip2_text.dat", "missing.csv", "csv_dir.csv"):
        add("opt-catalog", ["catalog", "build", "--hip2", f[name], "-o", fresh("c.stcat")], expect="error")
    for name in f.catalogs:
        add("catalog-file", ["catalog", "info", f[name]], expect="error")
        add("catalog-file", ["stars", "--ra-deg", "1", "--dec-deg", "2", "--catalog", f[name]], expect="error")
        add("catalog-file", ["solve", sample, "--fov-deg", "10", "--catalog", f[name]], expect="error")
        add("catalog-file", ["simulate", "--random", "--catalog", f[name], "-o", fresh("s.npy")], expect="error")
    add("catalog-file", ["design", "--catalog", f["catalog_trunc.stcat"]], expect="error")
    for v in ("abc", "-1", "1e3", "99999999999999999999999"):
        add("opt-demo", ["demo", f"--seed={v}"], expect="error" if v in ("abc", "1e3") else None)
    # -- camera TOMLs through every command that reads one
    may_accept = (  # files a reader may accept or refuse (absurd but typed values)
                  "cam_default.toml", "cam_small.toml", "unicode.toml", "huge_comments.toml", "huge_array.toml",
                  "focal_huge.toml", "focal_tiny.toml", "tilt_90.toml", "k1_huge.toml", "principal_far.toml",
                  "sensor_1px.toml", "sensor_long.toml", "tilt_huge.toml", "exposure_huge.toml", "full_well_huge.toml",
                  "cosmic_hits_huge.toml", "psf_sigma_huge.toml", "deep_tables.toml", "deep_inline.toml",
                  "deep_arrays.toml", "sensor_1e10px.toml", "passband_reversed.toml", "adc_bits_100.toml",
                  "hot_fraction_2.toml", "transmission_2.toml", "qe_passwd.toml", "psf_sigma_zero.toml",
                  "width_int64_max.toml", "width_bigint.toml", "gain_zero.toml")
    # Faults only the sensor model sees ([detector], [exposure], [design], the radiometric [optics] keys): stars
    # reads the geometry alone, detect the geometry and [detector] gain_e_per_dn.
    sensor_only = ("gain_string.toml", "gain_negative.toml", "gain_nan.toml", "gain_zero.toml", "adc_bits_100.toml",
                   "adc_bits_bigint.toml", "adc_bits_float.toml", "read_noise_inf.toml", "qe_missing.toml",
                   "qe_number.toml", "detector_unknown.toml", "detector_scalar.toml", "exposure_zero.toml",
                   "exposure_nan.toml", "design_ksigma_string.toml", "flux_standard_bad.toml",
                   "passband_reversed.toml", "passband_nan.toml", "transmission_2.toml", "aperture_missing.toml",
                   "hot_fraction_2.toml", "psf_sigma_zero.toml", "psf_sigma_huge.toml", "qe_passwd.toml")
    gain_faults = ("gain_string.toml", "gain_negative.toml", "gain_nan.toml", "gain_zero.toml", "detector_scalar.toml")
    for k, name in enumerate(f.tomls):
        t = f[name]
        exp = None if name in may_accept else "error"
        geometry_exp = None if name in sensor_only else exp
        # simulate and design read every section; detect (camera + gain) and stars (camera) a third each.
        # sensor_long: 80 Mpx, the simulator's ~30 bytes per pixel pass 2 GB (open, a Rust fix): full suite only.
        add("toml", ["simulate", "--random", "--camera", t, "-o", fresh("s.npy")], expect=exp,
            heavy=name == "sensor_long.toml")
        add("toml", ["design", "--no-catalog", "--camera", t], expect=exp)
        if k % 3 == 0:
            add("toml", ["detect", f["valid.png"], "--camera", t],
                expect="error" if name in gain_faults else geometry_exp)
        if k % 3 == 1:
            add("toml", ["stars", "--ra-deg", "83.8", "--dec-deg", "-5.4", "--camera", t], expect=geometry_exp)
        if name in ("cam_default.toml", "deep_arrays.toml", "binary.toml", "sensor_1e10px.toml", "focal_nan.toml",
                    "gain_string.toml", "width_bigint.toml", "cam_small.toml", "latin1.toml", "missing.toml"):
            add("toml", ["solve", sim_fits, "--camera", t, *solve_fast], expect=None)
            add("toml", ["track", f["track:valid"], "--camera", t], expect=None)
            add("toml", ["solve", "--centroids", f["valid.csv"], "--camera", t, *solve_fast], expect=None)
    # -- centroid CSVs
    for name in f.csvs:
        exp = None if name in ("valid.csv", "utf8_bom.csv", "million_rows.csv", "negative.csv", "huge_values.csv",
                               "nan.csv", "inf.csv", "three_rows.csv", "sigma_nan.csv", "sigma_negative.csv",
                               "flux_nan.csv", "unicode_header.csv", "latin1.csv") else "error"
        add("csv", ["solve", "--centroids", f[name], "--camera", "default", *solve_fast], expect=exp)
        add("csv", ["solve", "--centroids", f[name], "--fov-deg", "16", "--width-px", "1024", "--height-px", "1024",
                    *solve_fast, "--json"], expect=exp)
    add("csv", ["solve", "--centroids", f["valid.csv"]], expect="error")
    add("csv", ["solve", "--centroids", f["valid.csv"], "--camera", "default", "--overlay", fresh("o.png")],
        expect="error")
    add("csv", ["solve", "--centroids", f["valid.csv"], "--centroids", f["nan.csv"], "--camera", "default",
                "--wcs", "--corr", "--out-dir", fresh("csv_batch")], expect=None)
    # -- track folders
    for name in f.track_dirs:
        exp = None if name in ("track:valid", "track:png_frames", "track:unicode ✓ dir", "track:mixed_formats",
                               "track:with_subdir_npy", "track:fortran.npy", "track:big_endian.npy",
                               "track:same_as_previous.npy", "track:float16.npy", "track:uint64.npy",
                               "track:int64_negative.npy", "track:nan.npy", "track:inf.npy") else "error"
        add("track-dir", ["track", f[name]], expect=exp)
        if name in ("track:valid", "track:fortran.npy", "track:object.npy", "track:header_huge.npy"):
            add("track-dir", ["track", f[name], "--prior", "83.8,-5.4,0", "-o", fresh("s.json"),
                              "--plot", fresh("p.png")], expect=exp)
    # -- batch solve: folders, globs, --out-dir, --wcs/--corr/--overlay, --jobs
    hostile_dir = f.root / "batch_hostile"
    hostile_dir.mkdir()
    for name in ("valid.png", "empty.png", "random.jpg", "bomb_header.tif", "bomb_110mpx.png", "trunc_half.fits",
                 "mutated.fits.gz", "rgba.png", "fits_all_nan.fits", "one_px.png"):
        shutil.copy(f.paths[name], hostile_dir / name)
    shutil.copy(f.paths["sample.jpg"], hostile_dir / "sample.jpg")
    hd = os.fspath(hostile_dir)
    add("batch", ["solve", hd, *solve_fast])
    add("batch", ["solve", hd, *solve_fast, "--json"])
    add("batch", ["solve", hd, *solve_fast, "--out-dir", fresh("od"), "--wcs", "--corr", "--overlay"])
    add("batch", ["solve", hd, *solve_fast, "--jobs", "2", "--out-dir", fresh("od2"), "--wcs", "--corr"])
    add("batch", ["solve", os.path.join(hd, "*.png"), *solve_fast])
    add("batch", ["solve", os.path.join(hd, "[.png"), *solve_fast], expect="error")
    add("batch", ["solve", os.path.join(hd, "*.nothing"), *solve_fast], expect="error")
    add("batch", ["solve", os.path.join(os.fspath(f.root), "**", "*.fits"), *solve_fast])
    add("batch", ["solve", f["unsupported_dir"]], expect="error")
    add("batch", ["solve", f["track:empty"]], expect="error")
    add("batch", ["solve", hd, "--wcs", fresh("one.wcs")], expect="error")
    od_file = existing("od_is_file")
    add("batch", ["solve", hd, "--wcs", "--out-dir", od_file], expect="error", guards=(od_file,))
    add("batch", ["solve", sample, "--fov-deg", "10", "--wcs", sample], expect="error", guards=(sample,))
    add("batch", ["solve", sample, "--fov-deg", "10", "--wcs", "--out-dir", fresh("missing/nested/dir")],
        expect=None)
    add("batch", ["solve", sample, sample, "--fov-deg", "10"], expect=None)
    add("batch", ["solve", sample, f["missing.png"], "--fov-deg", "10"], expect="error")
    add("batch", ["solve", *[os.fspath(f.root / f"missing_{k}.png") for k in range(3000)]], expect="error")
    add("batch", ["solve"], expect="error")
    # -- outputs: existing files are never replaced without --overwrite; missing folders; outputs that are folders
    e = existing("ov.png")
    add("output", ["detect", f["valid.png"], "--overlay", e], expect="error", guards=(e,))
    e = existing("w.wcs")
    add("output", ["solve", sample, "--fov-deg", "10", "--wcs", e], guards=(e,))
    e = existing("c.csv")
    add("output", ["solve", sample, "--fov-deg", "10", "--corr", e], guards=(e,))
    e = existing("o.png")
    add("output", ["solve", sample, "--fov-deg", "10", "--overlay", e], guards=(e,))
    od = out / f"{len(cases):04d}_od_existing"
    od.mkdir()
    stem = Path(sample).stem
    for suffix in (".wcs", ".corr.csv", ".overlay.png"):
        (od / (stem + suffix)).write_bytes(b"sentinel\n")
    add("output", ["solve", sample, "--fov-deg", "10", "--out-dir", os.fspath(od), "--wcs", "--corr", "--overlay"],
        guards=tuple(os.fspath(od / (stem + s)) for s in (".wcs", ".corr.csv", ".overlay.png")))
    e = existing("series.csv")
    add("output", ["track", f["track:valid"], "-o", e], expect="error", guards=(e,))
    e = existing("plot.png")
    add("output", ["track", f["track:valid"], "--plot", e], expect="error", guards=(e,))
    e = existing("sim.npy")
    add("output", ["simulate", "--random", "-o", e], expect="error", guards=(e,))
    e2 = fresh("sim2.npy")
    Path(e2 + ".truth.json").write_bytes(b"sentinel\n")
    add("output", ["simulate", "--random", "-o", e2], expect="error", guards=(e2 + ".truth.json",))
    e = existing("cat.stcat")
    add("output", ["catalog", "build", "-o", e], expect="error", guards=(e,))
    e = existing("s.jpg")
    add("output", ["sample", "-o", e], expect="error", guards=(e,))
    for argv in (["detect", f["valid.png"], "--overlay", fresh("no/such/dir/ov.png")],
                 ["simulate", "--random", "-o", fresh("no/such/dir/s.npy")],
                 ["track", f["track:valid"], "-o", fresh("no/such/dir/s.csv")],
                 ["track", f["track:valid"], "--plot", fresh("no/such/dir/p.png")],
                 ["catalog", "build", "-o", fresh("no/such/dir/c.stcat")],
                 ["sample", "-o", fresh("no/such/dir/s.jpg")],
                 ["solve", sample, "--fov-deg", "10", "--wcs", fresh("no/such/dir/w.wcs")],
                 ["detect", f["valid.png"], "--overlay", os.fspath(out)],
                 ["simulate", "--random", "-o", os.fspath(out) + "/.npy"],
                 ["sample", "-o", os.fspath(out)],
                 ["catalog", "build", "-o", os.fspath(out)],
                 ["track", f["track:valid"], "-o", "/proc/version.csv"],
                 ["detect", f["valid.png"], "--overlay", "/proc/sys/kernel/ov.png"]):
        add("output", argv, expect=None)
    # -- argument-parser edges
    for argv in ([], ["bogus"], ["detect"], ["detect", f["valid.png"], "--max-stars"], ["stars"],
                 ["stars", "--ra-deg", "1"], ["simulate", "--random", "-o"], ["catalog"], ["catalog", "bogus"],
                 ["detect", f["valid.png"], "--max-stars", "5", "--max-stars", "6"], ["detect", "--", "-dash.png"],
                 ["detect", f["valid.png"], "--unknown-option"], ["solve", "--centroids"],
                 ["detect", "\udcff.png"], ["detect", f["valid.png"], "--camera", ""], ["detect", ""]):
        add("argv", argv, expect="error" if argv != ["detect", f["valid.png"], "--max-stars", "5", "--max-stars", "6"]
            else None)
    # -- broken pipe (`startrack ... | head -c1`)
    for argv in (["stars", "--ra-deg", "83.8", "--dec-deg", "-5.4"], ["stars", "--ra-deg", "1", "--dec-deg", "1",
                                                                      "--json"],
                 ["detect", sim_fits, "--json"], ["detect", sim_png], ["solve", sample, "--fov-deg", "10", "--json"],
                 ["solve", hd, *solve_fast], ["catalog", "info"], ["design", "--no-catalog"], ["demo", "--seed", "2"],
                 ["track", f["track:valid"]], ["--help"], ["design", "--help"],
                 ["simulate", "--random", "-o", fresh("p.npy")]):
        add("pipe", argv, pipe=True)
    return cases


# ==== Python API cases ============================================================================================

@dataclass
class ApiCase:
    id: str
    category: str
    call: str  # what is called, for the report
    fn: Callable[[], Any]
    names: tuple[str, ...]  # an error message must name one of these (case-insensitive)
    expect: str | None = None  # "error": returning is a finding
    heavy: bool = False

    @property
    def layer(self) -> str:
        """``core``: a call straight into the extension (argument conversion and checks are the bindings',
        ``crates/startrack-py``); ``python``: a function of the Python package."""
        return "core" if self.call.startswith(CORE_CALLS) else "python"


#: Calls that go straight to ``startrack._core`` (the package re-exports them unchanged).
CORE_CALLS = ("detect_stars", "centroid_windows", "Solver(", "Solver.", "Tracker", "Camera(", "Camera.", "quest(",
              "svd_attitude", "quaternion_", "matrix_to_quaternion", "pointing_from_quaternion", "Catalog",
              "PatternIndex", "SensorParams", "Simulator(", "render_frame")


def api_cases(f: Files) -> list[ApiCase]:
    import numpy as np

    import startrack
    from startrack import errors  # noqa: F401  (the worker imports the package before any case)

    cases: list[ApiCase] = []
    counter = Counter()

    def add(category: str, call: str, fn: Callable[[], Any], names: tuple[str, ...], expect: str | None = None,
            heavy: bool = False) -> None:
        counter[category] += 1
        cases.append(ApiCase(f"{category}-{counter[category]:03d}", category, call, fn, names, expect, heavy))

    @dataclass
    class Lazy:
        """Objects made once per worker, on first use."""

        cache: dict[str, Any] = field(default_factory=dict)

        def get(self, key: str, make: Callable[[], Any]) -> Any:
            if key not in self.cache:
                self.cache[key] = make()
            return self.cache[key]

    lazy = Lazy()

    def catalog() -> Any:
        return lazy.get("catalog", startrack.load_catalog)

    def camera() -> Any:
        return lazy.get("camera", lambda: startrack.default_camera().camera)

    def solver() -> Any:
        return lazy.get("solver", lambda: startrack.default_solver())

    def tracker() -> Any:
        return startrack.Tracker(catalog(), camera(), startrack.quaternion_from_pointing(83.8, -5.4, 0.0))

    def sim_image() -> Any:
        return lazy.get("sim", lambda: np.load(f.paths["good_frame.npy"]))

    def small() -> Any:
        return startrack.io.read_image(f.paths["valid.png"]).astype(np.uint16)

    def field_xy() -> Any:
        q = startrack.quaternion_from_pointing(83.8, -5.4, 0.0)
        return lazy.get("xy", lambda: catalog().stars_in_field(camera(), q).pixel_xy[:30].copy())

    # Arrays: dtypes, orders, strides, sizes, values.
    def arrays() -> Iterator[tuple[str, Callable[[], Any], bool, bool]]:
        """(label, make, must_fail, heavy)"""
        yield "bool", lambda: np.zeros((64, 64), bool), True, False
        yield "complex", lambda: np.zeros((64, 64), complex), True, False
        yield "object", lambda: np.zeros((64, 64), object), True, False
        yield "float16", lambda: np.zeros((64, 64), np.float16), True, False
        yield "int64", lambda: np.zeros((64, 64), np.int64), True, False
        yield "uint64", lambda: np.zeros((64, 64), np.uint64), True, False
        yield "int8", lambda: np.zeros((64, 64), np.int8), True, False
        yield "structured", lambda: np.zeros((64, 64), dtype=[("a", "<u2"), ("b", "<f4")]), True, False
        yield "str", lambda: np.full((8, 8), "x"), True, False
        yield "datetime", lambda: np.zeros((8, 8), "datetime64[s]"), True, False
        yield "big_endian_u16", lambda: small().astype(">u2"), False, False
        yield "fortran", lambda: np.asfortranarray(small()), False, False
        yield "transposed", lambda: small().T, False, False
        yield "negative_stride", lambda: small()[::-1, ::-1], False, False
        yield "step_2", lambda: small()[::2, ::3], False, False
        yield "zero_stride_small", lambda: np.broadcast_to(np.uint16(7), (64, 64)), False, False
        yield "broadcast_100000sq", lambda: np.broadcast_to(np.zeros(1, np.float32), (100_000, 100_000)), True, False
        yield "broadcast_row_100000sq", lambda: np.broadcast_to(np.zeros(100_000, np.uint8), (100_000, 100_000)), \
            True, False
        yield "broadcast_10000sq", lambda: np.broadcast_to(np.zeros(1, np.float32), (10_000, 10_000)), False, True
        yield "zero_rows", lambda: np.zeros((0, 64), np.uint16), True, False
        yield "zero_cols", lambda: np.zeros((64, 0), np.uint16), True, False
        yield "zero_zero", lambda: np.zeros((0, 0), np.float32), True, False
        yield "one_px", lambda: np.zeros((1, 1), np.uint16), False, False
        yield "one_row", lambda: np.zeros((1, 5000), np.uint16), False, False
        yield "nan", lambda: np.full((64, 64), np.nan), False, False
        yield "inf", lambda: np.full((64, 64), np.inf, np.float32), False, False
        yield "neg_inf_mixed", lambda: np.where(small() > 50, -np.inf, small()).astype(np.float64), False, False
        yield "nan_spots", lambda: np.where(small() > 50, np.nan, small()).astype(np.float32), False, False
        yield "huge_values", lambda: np.full((64, 64), 1e308), False, False
        yield "denormal", lambda: np.full((64, 64), 5e-324), False, False
        yield "three_d", lambda: np.zeros((3, 64, 64), np.uint16), True, False
        yield "rgb", lambda: np.zeros((64, 64, 3), np.uint8), None, False
        yield "one_d", lambda: np.zeros(64, np.uint16), True, False
        yield "zero_d", lambda: np.array(5.0), True, False
        yield "four_d", lambda: np.zeros((1, 1, 8, 8), np.uint16), True, False
        yield "list", lambda: [[1, 2], [3, 4]], None, False
        yield "none", lambda: None, True, False
        yield "string", lambda: "frame.png", None, False
        yield "bytes", lambda: b"\x00" * 64, True, False
        yield "memoryview", lambda: memoryview(np.zeros((8, 8), np.uint8)), None, False
        yield "masked", lambda: np.ma.masked_array(small(), mask=small() > 50), None, False
        yield "readonly", lambda: (lambda a: (a.setflags(write=False), a)[1])(small()), False, False
        yield "misaligned", lambda: np.frombuffer(b"\x00" + small().tobytes(), np.uint16, count=48 * 64,
                                                  offset=1).reshape(48, 64), False, False
        yield "huge_12k_sq", lambda: np.zeros((12_000, 12_000), np.uint8), True, True

    array_names = ("image", "dtype", "shape", "array", "pixel", "frame", "dimension", "size", "empty", "2-d", "px",
                   "convert")
    for label, make, must_fail, heavy in arrays():
        exp = "error" if must_fail else None
        add("api-detect-array", f"detect_stars(<{label}>)", lambda m=make: startrack.detect_stars(m()), array_names,
            exp, heavy)
        add("api-solve-image-array", f"Solver.solve_image(<{label}>, timeout_s=1)",
            lambda m=make: solver().solve_image(m(), timeout_s=1.0), array_names, exp, heavy)
        if label not in ("string",):
            add("api-solve-image-fn-array", f"solve_image(<{label}>, fov_deg=16, timeout_s=1)",
                lambda m=make: startrack.solve_image(m(), fov_deg=16.0, fov_max_error_deg=1.0, timeout_s=1.0),
                array_names, exp, heavy)
        add("api-tracker-step-array", f"Tracker.step(<{label}>, 0.0)", lambda m=make: tracker().step(m(), 0.0),
            array_names, None if not must_fail else "error", heavy)
    for label, make, must_fail, heavy in arrays():
        if label in ("fortran", "transposed", "negative_stride", "broadcast_100000sq", "zero_rows", "nan", "bool",
                     "three_d", "one_px", "object"):
            add("api-centroid-windows-array", f"centroid_windows(<{label}>, [[10, 10]])",
                lambda m=make: startrack.centroid_windows(m(), np.array([[10.0, 10.0]])), array_names,
                "error" if must_fail else None, heavy)
    # Keyword options of detect_stars, Solver, Solver.solve, Solver.solve_image, Tracker, Camera.
    floats = (NAN, INF, -INF, -1.0, 0.0, 1e20, "abc", 2**1100)
    import startrack.io  # noqa: F401  (startrack.io is a subpackage: not an attribute until imported)
    ints = (-1, 0, 2**64, 10**30, 1.5, "abc", None)

    def kw_cases(category: str, call: str, fn: Callable[[dict[str, Any]], Any], spec: dict[str, tuple[Any, ...]],
                 ok_values: dict[str, tuple[Any, ...]]) -> None:
        for key, values in spec.items():
            for v in values:
                must = "error"
                if v in ok_values.get(key, ()) or (isinstance(v, float) and math.isnan(v) and
                                                   any(isinstance(o, float) and math.isnan(o)
                                                       for o in ok_values.get(key, ()))):
                    must = None
                add(category, f"{call}({key}={v!r:.40})", lambda k=key, v=v: fn({k: v}), (key, *ALIASES.get(key, ())),
                    must)

    det_float = ("k_sigma", "sigma_dn", "background_dn", "psf_sigma_px", "gain_e_per_dn", "saturation_dn",
                 "sharp_sigma_min_px", "elongation_max", "min_separation_px", "max_psf_sigma_px", "min_snr")
    det_int = ("max_stars", "local_background_cell_px", "roi_px", "min_pixels", "max_region_px")
    okv = {"k_sigma": (1e20,), "background_dn": (-1.0, 0.0, 1e20), "saturation_dn": (1e20, 0.0, -1.0, INF, -INF),
           "sigma_dn": (1e20,), "gain_e_per_dn": (1e20,), "psf_sigma_px": (1e20,), "min_snr": (0.0, 1e20, -1.0),
           "sharp_sigma_min_px": (0.0, 1e20), "elongation_max": (1e20,), "min_separation_px": (0.0, 1e20),
           "max_psf_sigma_px": (1e20,), "max_stars": (0,), "local_background_cell_px": (0, None),
           "min_pixels": (0,), "max_region_px": (), "roi_px": (), "sigma_dn_": ()}
    for k in ("sigma_dn", "background_dn", "psf_sigma_px", "gain_e_per_dn", "saturation_dn", "sharp_sigma_min_px",
              "max_psf_sigma_px", "local_background_cell_px"):
        okv[k] = (*okv.get(k, ()), None)
    kw_cases("api-detect-kw", "detect_stars(img, ...)", lambda kw: startrack.detect_stars(small(), **kw),
             {**{k: floats for k in det_float}, **{k: ints for k in det_int}}, okv)
    add("api-detect-kw", "detect_stars(img, centroid='bogus')", lambda: startrack.detect_stars(small(), centroid="x"),
        ("centroid",), "error")
    add("api-detect-kw", "detect_stars(img, centroid=5)", lambda: startrack.detect_stars(small(), centroid=5),
        ("centroid",), "error")
    add("api-detect-kw", "detect_stars(img, bogus=1)", lambda: startrack.detect_stars(small(), bogus=1), ("bogus",),
        "error")
    solver_float = ("pattern_tolerance", "match_radius_frac", "false_match_threshold", "brightness_rank_factor",
                    "outlier_gate_sigma", "default_sigma_px", "mag_limit_v", "max_sigma_cross_arcsec",
                    "max_sigma_roll_arcsec", "max_residual_ratio")
    solver_int = ("pattern_checking_stars", "max_centroids")

    def mk_solver(kw: dict[str, Any]) -> Any:
        return startrack.Solver(catalog(), lazy.get("index", lambda: startrack.load_index(catalog())), **kw)

    kw_cases("api-solver-kw", "Solver(cat, idx, ...)", mk_solver,
             {**{k: floats[:7] for k in solver_float}, **{k: ints[:6] for k in solver_int}},
             {"mag_limit_v": (-1.0, 0.0, 1e20, INF, -INF), "max_sigma_cross_arcsec": (1e20,),
              "max_sigma_roll_arcsec": (1e20,), "max_residual_ratio": (1e20, INF), "brightness_rank_factor": (1e20,), "outlier_gate_sigma": (1e20,),
              "false_match_threshold": (0.0,), "default_sigma_px": (1e20,)})
    solve_kw = {"width_px": ints[:6], "height_px": ints[:6], "fov_estimate_deg": floats[:7],
                "fov_max_error_deg": floats[:7], "timeout_s": floats[:7], "max_candidates": ints[:6],
                "sigma_px": (NAN, -1.0, 0.0, INF, "abc", np.zeros(3), np.full(30, np.nan))}

    def do_solve(kw: dict[str, Any]) -> Any:
        base: dict[str, Any] = {"width_px": 1024, "height_px": 1024, "fov_estimate_deg": 16.0,
                                "fov_max_error_deg": 1.0, "timeout_s": 1.0}
        base.update(kw)
        return solver().solve(field_xy(), **base)

    kw_cases("api-solve-kw", "Solver.solve(xy, width_px=1024, height_px=1024, fov_estimate_deg=16, ...)", do_solve,
             solve_kw, {"timeout_s": (0.0, 1e20, INF), "fov_max_error_deg": (0.0, 1e20), "max_candidates": (0,),
                        "fov_estimate_deg": (1e20,)})
    xy_bad: dict[str, Any] = {
        "nan": np.full((10, 2), np.nan), "inf": np.full((10, 2), np.inf), "three_cols": np.zeros((10, 3)),
        "empty": np.zeros((0, 2)), "one_d": np.zeros(7), "strings": [["a", "b"]], "object": np.zeros((5, 2), object),
        "million": np.random.default_rng(0).uniform(0, 1024, (1_000_000, 2)), "complex": np.zeros((10, 2), complex),
        "none": None, "huge_values": np.full((10, 2), 1e308), "negative": np.full((10, 2), -5.0),
        "fortran": "fortran", "duplicates": "duplicates",
    }
    for label, xy in xy_bad.items():
        def call(xy: Any = xy, label: str = label) -> Any:
            if label == "fortran":
                xy = np.asfortranarray(field_xy())
            if label == "duplicates":
                xy = np.repeat(field_xy()[:1], 30, axis=0)
            return solver().solve(xy, width_px=1024, height_px=1024, fov_estimate_deg=16.0, fov_max_error_deg=1.0,
                                  timeout_s=1.0)
        must = "error" if label in ("nan", "inf", "three_cols", "one_d", "strings", "complex", "none") else None
        add("api-solve-xy", f"Solver.solve(<{label}>)", call, ("xy", "centroid", "shape", "px", "finite"), must)
        add("api-solve-centroids", f"solve_centroids(<{label}>, camera=default)",
            lambda xy=xy, label=label: startrack.solve_centroids(
                np.asfortranarray(field_xy()) if label == "fortran" else xy, camera=camera(), timeout_s=1.0),
            ("xy", "centroid", "shape", "px", "finite", "float", "number", "convert"), must)
    for kw, names in (({"camera": "cam"}, ("camera",)), ({"camera": camera(), "fov_estimate_deg": 10.0},
                                                          ("camera", "fov")),
                      ({}, ("width", "height", "fov", "camera")), ({"width_px": 1024}, ("height", "fov", "camera"))):
        add("api-solve-kw", f"Solver.solve(xy, {sorted(kw)})", lambda kw=kw: solver().solve(field_xy(), **kw), names,
            "error")
    sim_kw = {"fov_estimate_deg": floats[:7], "timeout_s": floats[:7], "max_centroids": ints[:6],
              "saturation_dn": floats[:7], "gain_e_per_dn": floats[:7], "max_candidates": ints[:6],
              "fov_max_error_deg": floats[:7]}
    kw_cases("api-solve-image-kw", "Solver.solve_image(img, timeout_s=1, ...)",
             lambda kw: solver().solve_image(small(), **{"timeout_s": 1.0, **kw}), sim_kw,
             {"timeout_s": (0.0, 1e20, INF), "saturation_dn": (1e20, 0.0, -1.0, INF, -INF), "gain_e_per_dn": (1e20,),
              # without an FOV estimate the core does not use fov_max_error_deg
              "fov_max_error_deg": (0.0, 1e20, NAN, INF, -INF, -1.0), "max_candidates": (0,),
              "fov_estimate_deg": (1e20,), "max_centroids": (0,)})
    add("api-solve-image-kw", "Solver.solve_image(img, also=[5])", lambda: solver().solve_image(small(), also=[5]),
        ("also", "solver"), "error")
    add("api-solve-image-kw", "Solver.solve_image(img, camera=<Camera 64x48>)",
        lambda: solver().solve_image(sim_image(), camera=startrack.Camera(64, 48, 100.0)),
        ("camera", "shape", "size", "width", "height"), "error")
    py_kw = {"fov_deg": (NAN, INF, -1.0, 0.0, "abc", 1e20), "fov_max_error_deg": (NAN, -1.0, "abc", 1e20),
             "max_centroids": (-1, 0, 2**64, 1.5, "abc"), "timeout_s": (NAN, -1.0, "abc", 1e20),
             "gain_e_per_dn": (NAN, -1.0, 0.0, "abc"), "camera": ("cam", 5, f.paths["cam_small.toml"]),
             "solver": ("solver", 5)}
    kw_cases("api-solve-image-fn-kw", "solve_image(img, timeout_s=1, ...)",
             lambda kw: startrack.solve_image(small(), **{"timeout_s": 1.0, **kw}), py_kw,
             {"timeout_s": (1e20,), "fov_max_error_deg": (1e20, NAN, -1.0), "fov_deg": (1e20,), "max_centroids": (0,)})
    py_c_kw = {"width_px": (-1, 0, 2**64, "abc", 1.5), "height_px": (-1, 0, "abc"), "fov_deg": (NAN, -1.0, "abc"),
               "fov_max_error_deg": (NAN, "abc"), "sigma_px": (NAN, -1.0, "abc"), "timeout_s": (NAN, "abc"),
               "camera": ("cam", 5)}
    kw_cases("api-solve-centroids-kw", "solve_centroids(xy, width_px=1024, height_px=1024, fov_deg=16, ...)",
             lambda kw: startrack.solve_centroids(field_xy(), **{"width_px": 1024, "height_px": 1024, "fov_deg": 16.0,
                                                                "timeout_s": 1.0, **kw}), py_c_kw, {})
    # Files through the readers and the image solvers.
    file_names_must_ok = ("valid.png", "valid.jpg", "valid.tif", "valid.bmp", "valid.fits", "valid.fits.gz",
                          "png16.png", "tif16.tif", "rgba.png", "rgb.png", "la.png", "palette.png", "bilevel.png",
                          "rgb.jpg", "cmyk.jpg", "rgb.tif", "one_px.png", "one_px.fits", "fits_cube3.fits",
                          "fits_u8.fits", "fits_i32_neg.fits", "UPPER.PNG")
    for name in f.images:
        p = f.paths[name]
        heavy = name in f.heavy
        nm = (p.name[:60], "file", "image", "fits", "png", "tiff", "jpeg")
        exp = None if name in file_names_must_ok or name.startswith(("name:", "mutated", "fits_", "tif", "one_",
                                                                     "bomb_90", "bomb_64", "noise", "black",
                                                                     "saturated", "misnamed", "cmyk",
                                                                     "unreadable", "locked_dir")) else "error"
        add("api-load-image", f"io.load_image({name!r})", lambda p=p: startrack.io.load_image(p), nm, exp, heavy)
        add("api-solve-image-file", f"solve_image({name!r}, timeout_s=1)",
            lambda p=p: startrack.solve_image(p, timeout_s=1.0), nm, exp, heavy)
    for bad in (123, None, b"\xff\xfe.png", ["a.png"], Path("")):
        add("api-load-image", f"io.load_image({bad!r})", lambda b=bad: startrack.io.load_image(b),
            ("path", "file", "str", "image"), "error")
    add("api-load-image", "io.to_grey(zeros((4,4,7)))", lambda: startrack.io.to_grey(np.zeros((4, 4, 7))),
        ("channel",), "error")
    add("api-load-image", "io.to_grey(zeros((4,)))", lambda: startrack.io.to_grey(np.zeros(4)), ("dimension",),
        "error")
    from startrack.solve import read_centroids_csv

    for name in f.csvs:
        p = f.paths[name]
        exp = None if name in ("valid.csv", "million_rows.csv", "negative.csv", "huge_values.csv", "nan.csv",
                               "inf.csv", "three_rows.csv", "header_only.csv", "sigma_nan.csv", "sigma_negative.csv", "flux_nan.csv",
                               "unicode_header.csv", "utf8_bom.csv", "latin1.csv") else "error"
        add("api-csv", f"read_centroids_csv({name!r})", lambda p=p: read_centroids_csv(p), (p.name, "csv"), exp)
    # Camera TOML and the sensor behind it.
    from startrack.camera import CameraDescription, description_from_dict, load_camera
    from startrack.sensor import load_sensor

    for name in f.tomls:
        p = f.paths[name]
        add("api-camera-toml", f"load_camera({name!r})", lambda p=p: load_camera(p), (p.name,), None)
        add("api-camera-toml", f"load_sensor({name!r})", lambda p=p: load_sensor(p), (p.name,), None)
        add("api-camera-toml", f"simulate_frame({name!r}, q, seed=0)",
            lambda p=p: startrack.simulate_frame(p, startrack.quaternion_from_pointing(10, 20, 0), seed=0),
            (p.name, "width_px * height_px", "cosmic hits", "psf_sigma_px", "smear"), None,
            heavy=name == "sensor_long.toml")
    for doc, names in (({"sensor": {"width_px": 10, "height_px": 10}, "optics": {"focal_length_px": NAN}},
                        ("focal",)),
                       ({"sensor": [], "optics": {}}, ("sensor",)), ({}, ("sensor",)), ({"sensor": None}, ("sensor",)),
                       ({"sensor": {"width_px": 2**70, "height_px": 10}, "optics": {"focal_length_px": 5.0}},
                        ("width",)),
                       ({"sensor": {"width_px": 10, "height_px": 10}, "optics": {"focal_length_px": 5.0, "k1": 1j}},
                        ("k1",))):
        add("api-camera-dict", f"description_from_dict({doc!r:.60})", lambda d=doc: description_from_dict(d), names,
            "error")
    for kw, names in (({"width_px": 10, "height_px": 10}, ("focal",)),
                      ({"width_px": "10", "height_px": 10, "focal_length_px": 5.0}, ("width",)),
                      ({"width_px": 10, "height_px": 10, "focal_length_px": 5.0, "extra": 5}, ("extra",)),
                      ({"width_px": 10, "height_px": 10, "focal_length_px": 5.0, "passband_nm": "ab"}, ("passband",)),
                      ({"width_px": 2**64, "height_px": 10, "focal_length_px": 5.0}, ("width",))):
        add("api-camera-dict", f"CameraDescription(**{kw!r:.60})", lambda kw=kw: CameraDescription(**kw), names,
            "error")
    cam_f = ("focal_length_px", "k1", "k2", "k3", "p1", "p2", "tilt_x_rad", "tilt_y_rad")
    for key in cam_f:
        for v in (NAN, INF, -1.0, 1e20, "abc"):
            kw = {"focal_length_px": 100.0, key: v}
            add("api-camera", f"Camera(64, 48, {kw!r:.60})", lambda kw=kw: startrack.Camera(64, 48, **kw), (key, "tilt"),
                None if v in (-1.0, 1e20) else "error")
    for w, h in ((0, 10), (-1, 10), (2**64, 10), (10**30, 10), (1.5, 10), ("a", 10), (100_000, 100_000), (1, 1)):
        add("api-camera", f"Camera({w!r:.30}, {h}, 100)", lambda w=w, h=h: startrack.Camera(w, h, 100.0),
            ("width", "height"), None if (w, h) in ((1, 1), (100_000, 100_000)) else "error")
    for fov in (NAN, 0.0, 180.0, 360.0, -5.0, 1e20):
        add("api-camera", f"Camera.from_fov(64, 48, {fov})", lambda fov=fov: startrack.Camera.from_fov(64, 48, fov),
            ("fov",), "error")
    for pp in ((NAN, 1.0), (1e300, 1.0), ("a", 1.0), (1.0,)):
        add("api-camera", f"Camera(64, 48, 100, principal_point_px={pp})",
            lambda pp=pp: startrack.Camera(64, 48, 100.0, principal_point_px=pp), ("principal",),
            None if pp == (1e300, 1.0) else "error")
    for label, arr, must in (("nan", np.full((3, 2), np.nan), None), ("three_cols", np.zeros((3, 3)), "error"),
                             ("object", np.zeros((3, 2), object), None), ("empty", np.zeros((0, 2)), None),
                             ("huge", np.full((3, 2), 1e308), None), ("strings", [["a", "b"]], "error"),
                             ("fortran", np.asfortranarray(np.ones((5, 2))), None)):
        add("api-camera-rays", f"Camera.pixel_to_ray(<{label}>)", lambda a=arr: camera().pixel_to_ray(a),
            ("xy", "shape", "pixel", "float", "array"), must)
        a3 = np.zeros((3, 2)) if label == "three_cols" else (np.zeros((3, 4)) if label != "nan" else arr)
        add("api-camera-rays", f"Camera.ray_to_pixel(<{label}>)",
            lambda a=(arr if label not in ("three_cols", "fortran") else a3): camera().ray_to_pixel(a),
            ("v_cam", "shape", "ray", "float", "array"), None if label in ("nan", "empty", "huge") else "error")
        add("api-camera-rays", f"Camera.is_on_sensor(<{label}>)", lambda a=arr: camera().is_on_sensor(a),
            ("xy", "shape", "pixel", "float", "array"), must)
    # Tracker.
    tr_kw = {"mag_limit_v": floats[:7], "max_stars": ints[:6], "min_matches": ints[:6], "roi_px": ints[:6],
             "k_sigma": floats[:7], "max_window_px": ints[:6], "window_k_sigma": floats[:7],
             "gate_min_px": floats[:7], "max_coast_frames": ints[:6], "rate_beta": floats[:7],
             "initial_rate_sigma_deg_s": floats[:7], "search_radius_px": floats[:7],
             "acquire_min_matches": ints[:6], "acquire_max_candidates": ints[:6], "psf_sigma_px": floats[:7],
             "gain_e_per_dn": floats[:7], "prior_q_xyzw": (np.zeros(4), np.full(4, np.nan), np.zeros(3), "abc")}
    kw_cases("api-tracker-kw", "Tracker(cat, cam, ...)",
             lambda kw: startrack.Tracker(catalog(), camera(), **kw), tr_kw,
             {"mag_limit_v": (-1.0, 0.0, 1e20), "max_coast_frames": (0,), "search_radius_px": (1e20,),
              "gate_min_px": (1e20,), "initial_rate_sigma_deg_s": (1e20, 0.0), "max_window_px": (),
              "k_sigma": (1e20,), "window_k_sigma": (1e20,), "gain_e_per_dn": (1e20,), "psf_sigma_px": (1e20,),
              "rate_beta": (0.0,), "acquire_max_candidates": (0,)})

    def steps(times: tuple[Any, ...]) -> Any:
        t = tracker()
        img = sim_image()
        return [t.step(img, tt).state for tt in times]

    for times in ((NAN,), (INF,), (-INF,), (1e308, -1e308), (0.0, 0.0), (1.0, 0.5), ("abc",), (None,), (2**1100,)):
        add("api-tracker-step", f"Tracker.step(img, {times!r:.40})", lambda t=times: steps(t), ("time",),
            "error" if times in ((NAN,), (INF,), (-INF,), ("abc",), (None,)) else None)
    add("api-tracker-step", "Tracker.step(<64x48 frame>)", lambda: tracker().step(small(), 0.0),
        ("shape", "size", "frame", "width", "height", "camera"), "error")
    add("api-tracker-step", "Tracker.set_prior(nan)", lambda: tracker().set_prior(np.full(4, np.nan)),
        ("prior", "quaternion", "q_xyzw"), "error")
    add("api-tracker-step", "Tracker.set_prior([1,2])", lambda: tracker().set_prior([1.0, 2.0]),
        ("prior", "quaternion", "shape"), "error")
    # Attitude and quaternion functions.
    v = np.eye(3)
    for label, call, fn, names, must in (
        ("quest nan", "quest(nan vectors)", lambda: startrack.quest(np.full((3, 3), np.nan), v, 1e-5),
         ("v_cam", "finite", "vector"), "error"),
        ("quest one", "quest(1 vector)", lambda: startrack.quest(v[:1], v[:1], 1e-5), ("vector", "need", "2"),
         "error"),
        ("quest shape", "quest(shape mismatch)", lambda: startrack.quest(v, v[:2], 1e-5), ("shape",), "error"),
        ("quest sigma", "quest(sigma=-1)", lambda: startrack.quest(v, v, -1.0), ("sigma",), "error"),
        ("quest sigma len", "quest(sigma len 2)", lambda: startrack.quest(v, v, np.ones(2)), ("sigma", "shape"),
         "error"),
        ("quest zero", "quest(zero vectors)", lambda: startrack.quest(np.zeros((3, 3)), v, 1e-5),
         ("vector", "unit", "zero", "norm", "degenerate"), "error"),
        ("quest parallel", "quest(parallel)", lambda: startrack.quest(np.tile(v[:1], (3, 1)), np.tile(v[:1], (3, 1)),
                                                                      1e-5), ("degenerate", "parallel"), "error"),
        ("svd nan", "svd_attitude(nan)", lambda: startrack.svd_attitude(np.full((3, 3), np.nan), v, 1e-5),
         ("v_cam", "finite"), "error"),
        ("svd strings", "svd_attitude(strings)", lambda: startrack.svd_attitude([["a"]], v, 1e-5),
         ("v_cam", "float", "shape", "array"), "error"),
        ("q2m nan", "quaternion_to_matrix(nan)", lambda: startrack.quaternion_to_matrix(np.full(4, np.nan)),
         ("quaternion", "q_xyzw"), "error"),
        ("q2m zero", "quaternion_to_matrix(0)", lambda: startrack.quaternion_to_matrix(np.zeros(4)),
         ("quaternion", "q_xyzw"), "error"),
        ("q2m len", "quaternion_to_matrix(len 3)", lambda: startrack.quaternion_to_matrix(np.ones(3)),
         ("quaternion", "shape", "4"), "error"),
        ("m2q bad", "matrix_to_quaternion(2*I)", lambda: startrack.matrix_to_quaternion(2 * np.eye(3)),
         ("rotation", "matrix"), "error"),
        ("m2q nan", "matrix_to_quaternion(nan)", lambda: startrack.matrix_to_quaternion(np.full((3, 3), np.nan)),
         ("rotation", "matrix", "finite"), "error"),
        ("m2q shape", "matrix_to_quaternion(2x2)", lambda: startrack.matrix_to_quaternion(np.eye(2)),
         ("shape", "matrix", "3"), "error"),
        ("qfp nan", "quaternion_from_pointing(nan, 0, 0)", lambda: startrack.quaternion_from_pointing(NAN, 0, 0),
         ("ra",), "error"),
        ("qfp dec", "quaternion_from_pointing(0, 100, 0)", lambda: startrack.quaternion_from_pointing(0, 100, 0),
         ("dec",), None),  # a pointing past the pole is still a rotation
        ("qfp str", "quaternion_from_pointing('a', 0, 0)", lambda: startrack.quaternion_from_pointing("a", 0, 0),
         ("ra",), "error"),
        ("pfq zero", "pointing_from_quaternion(0)", lambda: startrack.pointing_from_quaternion(np.zeros(4)),
         ("quaternion", "q_xyzw"), "error"),
        ("pfq inf", "pointing_from_quaternion(inf)", lambda: startrack.pointing_from_quaternion(np.full(4, np.inf)),
         ("quaternion", "q_xyzw"), "error"),
    ):
        add("api-attitude", call, fn, names, must)
    # Catalog and index files.
    for name in f.catalogs:
        p = f.paths[name]
        add("api-catalog", f"load_catalog({name!r})", lambda p=p: startrack.load_catalog(p), (p.name,), "error")
        add("api-catalog", f"Catalog.from_bytes(<{name}>)",
            lambda p=p: startrack.Catalog.from_bytes(p.read_bytes() if p.is_file() else b""), ("catalog", "magic",
                                                                                              "file", "byte"), "error")
        add("api-catalog", f"PatternIndex.open({name!r}, cat)", lambda p=p: startrack.PatternIndex.open(p, catalog()),
            (p.name,), "error")
    for fmin, fmax in ((NAN, 10.0), (10.0, 5.0), (0.0, 1.0), (1.0, 1000.0), (-5.0, 10.0), (10.0, INF)):
        add("api-catalog", f"PatternIndex.build(cat, {fmin}, {fmax})",
            lambda a=fmin, b=fmax: startrack.PatternIndex.build(catalog(), a, b), ("fov",), "error")
    for kw in ({"stars_per_field": 0}, {"ratio_bins": 2**64}, {"ratio_bins": 10**7}, {"lattice_oversampling": NAN},
               {"density_cap": -1}, {"pattern_fraction": 2.0}, {"mag_limit_v": -50.0}):
        key = next(iter(kw))
        add("api-catalog", f"PatternIndex.build(cat, 10, 30, {kw})",
            lambda kw=kw: startrack.PatternIndex.build(catalog(), 10.0, 30.0, **kw), (key,),
            None if key == "mag_limit_v" else "error")
    add("api-catalog", "PatternIndex.from_bytes(b'junk', cat)",
        lambda: startrack.PatternIndex.from_bytes(b"junk" * 100, catalog()), ("index", "magic", "file", "byte"),
        "error")
    for key, val in (("fov", NAN), ("center", np.full(3, np.nan)), ("radius", -1.0), ("radius", NAN)):
        if key == "fov":
            fn = lambda: catalog().stars_in_field(camera(), np.full(4, np.nan))  # noqa: E731
            names = ("quaternion", "cam_from_icrs", "q_xyzw")
        elif key == "center":
            fn = lambda: catalog().cone(np.full(3, np.nan), 0.1)  # noqa: E731
            names = ("center",)
        else:
            fn = lambda v=val: catalog().cone(np.array([1.0, 0.0, 0.0]), v)  # noqa: E731
            names = ("radius",)
        add("api-catalog", f"Catalog query ({key}={val!r:.20})", fn, names, "error")
    add("api-catalog", "Catalog.find_hip(-1)", lambda: catalog().find_hip(-1), ("hip",), None)
    add("api-catalog", "Catalog.find_hip(2**64)", lambda: catalog().find_hip(2**64), ("hip",), None)
    # Simulator.
    q = np.array([0.0, 0.0, 0.0, 1.0])
    for label, kw, names, must in (
        ("q nan", {"cam_from_icrs_xyzw": np.full(4, np.nan)}, ("quaternion", "cam_from_icrs", "q_xyzw"), "error"),
        ("q zero", {"cam_from_icrs_xyzw": np.zeros(4)}, ("quaternion", "cam_from_icrs", "q_xyzw"), "error"),
        ("q len 3", {"cam_from_icrs_xyzw": np.ones(3)}, ("quaternion", "cam_from_icrs", "q_xyzw", "shape"), "error"),
        ("q str", {"cam_from_icrs_xyzw": "abc"}, ("quaternion", "cam_from_icrs", "q_xyzw"), "error"),
        ("seed -1", {"seed": -1}, ("seed",), "error"),
        ("seed 2**64", {"seed": 2**64}, ("seed",), "error"),
        ("seed 1.5", {"seed": 1.5}, ("seed",), "error"),
        ("exposure nan", {"exposure_s": NAN}, ("exposure",), "error"),
        ("exposure 0", {"exposure_s": 0.0}, ("exposure",), "error"),
        ("exposure str", {"exposure_s": "x"}, ("exposure",), "error"),
        ("rate nan", {"rate_cam_rad_s": np.full(3, np.nan)}, ("rate",), "error"),
        ("rate len 2", {"rate_cam_rad_s": np.ones(2)}, ("rate", "shape"), "error"),
        ("rate 1e6", {"rate_cam_rad_s": np.full(3, 1e6)}, ("rate", "smear"), None),
        ("mag_limit nan", {"mag_limit_v": NAN}, ("mag_limit",), "error"),
        ("fixed_pattern_seed -1", {"fixed_pattern_seed": -1}, ("seed",), "error"),
        ("windows bad", {"windows": [(0, 0, -5, 10)]}, ("window",), "error"),
        ("windows huge", {"windows": [(0, 0, 2**40, 2**40)]}, ("window",), "error"),
        ("windows str", {"windows": ["abc"]}, ("window",), "error"),
        ("camera str", {"camera_desc": "no_such.toml"}, ("no_such",), "error"),
        ("camera int", {"camera_desc": 5}, ("camera",), "error"),
        ("catalog str", {"catalog": "cat"}, ("catalog",), "error"),
    ):
        def sim(kw: dict[str, Any] = kw) -> Any:
            base: dict[str, Any] = {"camera_desc": f.paths["cam_small.toml"], "cam_from_icrs_xyzw": q, "seed": 0}
            base.update(kw)
            cd = base.pop("camera_desc")
            qq = base.pop("cam_from_icrs_xyzw")
            return startrack.simulate_frame(cd, qq, **base)
        add("api-simulate", f"simulate_frame(cam_small, q, {label})", sim, names, must)
    for kw, names in (({"gain_e_per_dn": NAN}, ("gain",)), ({"adc_bits": 100}, ("adc_bits",)),
                      ({"adc_bits": -1}, ("adc_bits",)), ({"adc_bits": 2**64}, ("adc_bits",)),
                      ({"full_well_e": -1.0}, ("full_well",)), ({"exposure_s": INF}, ("exposure",)),
                      ({"read_noise_e": "x"}, ("read_noise",)), ({"hot_pixel_fraction": 2.0}, ("hot_pixel",)),
                      ({"bogus": 1.0}, ("bogus",))):
        add("api-simulate", f"SensorParams(**{kw!r:.40})", lambda kw=kw: startrack.SensorParams(**kw), names, "error")
    for w, h, names in ((0, 10, ("width",)), (100_000, 100_000, ("width", "height", "px", "pixel")),
                        (-1, 10, ("width",)), (2**64, 10, ("width",)), (10, 10**12, ("height", "px", "pixel"))):
        add("api-simulate", f"Simulator({w}, {h})", lambda w=w, h=h: startrack.Simulator(w, h), names, "error")
    for label, args, names, must in (
        ("nan xy", (np.full(3, np.nan), np.zeros(3), np.ones(3)), ("x_px", "finite", "nan"), None),
        ("len mismatch", (np.zeros(3), np.zeros(2), np.ones(3)), ("length", "shape", "y_px", "electrons"), "error"),
        ("neg electrons", (np.zeros(3), np.zeros(3), -np.ones(3)), ("electrons",), "error"),
        ("inf electrons", (np.zeros(3), np.zeros(3), np.full(3, np.inf)), ("electrons",), "error"),
        ("huge electrons", (np.full(3, 5.0), np.full(3, 5.0), np.full(3, 1e300)), ("electrons",), None),
        ("strings", ("a", "b", "c"), ("x_px", "array", "float"), "error"),
        ("million stars", (np.zeros(1_000_000), np.zeros(1_000_000), np.ones(1_000_000)), ("x_px",), None),
    ):
        add("api-simulate", f"render_frame(32, 32, <{label}>)", lambda a=args: startrack.render_frame(32, 32, *a),
            names, must)
    for kw, names in (({"psf_sigma_px": NAN}, ("psf_sigma",)), ({"psf_sigma_px": 0.0}, ("psf_sigma",)),
                      ({"psf_sigma_px": 1e6}, ("psf_sigma",)), ({"seed": -1}, ("seed",)),
                      ({"sensor": "x"}, ("sensor",))):
        add("api-simulate", f"render_frame(32, 32, xyz, {kw!r:.40})",
            lambda kw=kw: startrack.render_frame(32, 32, np.zeros(1), np.zeros(1), np.ones(1), **kw), names,
            None if kw == {"psf_sigma_px": 1e6} else "error")
    from startrack.io.frame_files import write_image

    ex = f.root / "out" / "api_existing.npy"
    ex.write_bytes(b"sentinel")
    for label, fn, names in (
        ("existing", lambda: write_image(np.zeros((4, 4), np.uint16), ex), (ex.name, "exists")),
        ("bad suffix", lambda: write_image(np.zeros((4, 4), np.uint16), f.root / "out" / "x.jpg"), ("suffix",)),
        ("float image", lambda: write_image(np.zeros((4, 4)), f.root / "out" / "x2.npy"), ("image", "uint16")),
        ("missing dir", lambda: write_image(np.zeros((4, 4), np.uint16), f.root / "no" / "dir" / "x.npy"),
         ("x.npy", "dir")),
    ):
        add("api-write", f"write_image({label})", fn, names, "error")
    return cases


# ==== running =====================================================================================================

def _limits() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (AS_LIMIT_BYTES, AS_LIMIT_BYTES))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


@dataclass
class Run:
    status: int | None  # raw wait status (None: killed at the time limit)
    stdout: bytes
    stderr: bytes
    maxrss_kb: int
    wall_s: float
    timed_out: bool


def run_child(argv: list[str], env: dict[str, str], *, pipe: bool = False, nobody: bool = False,
              cwd: str | None = None, timeout_s: float = TIMEOUT_S) -> Run:
    """Runs ``argv`` in its own session; kills its process group after ``timeout_s``. Peak RSS from ``wait4``."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.monotonic()
        if nobody and os.getuid() == 0 and shutil.which(DROP_FILE_CAPS[0]):
            argv = DROP_FILE_CAPS + argv
        try:
            proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE if pipe else out,
                                    stderr=err, env=env, cwd=cwd, start_new_session=True, preexec_fn=_limits)
        except OSError as e:
            return Run(None, b"", f"cannot start: {e}".encode(), 0, 0.0, False)
        timed_out = threading.Event()

        def kill() -> None:
            timed_out.set()
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass

        timer = threading.Timer(timeout_s, kill)
        timer.start()
        head = b""
        if pipe:
            assert proc.stdout is not None
            head = proc.stdout.read(1)
            proc.stdout.close()
        _, status, ru = os.wait4(proc.pid, 0)
        timer.cancel()
        proc.returncode = os.waitstatus_to_exitcode(status)
        wall = time.monotonic() - t0
        try:  # anything the command left running in its group (a pool worker) goes too
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        out.seek(0)
        err.seek(0)
        return Run(None if timed_out.is_set() else status, head if pipe else out.read(), err.read(),
                   int(ru.ru_maxrss), wall, timed_out.is_set())


def _has_traceback(text: str) -> bool:
    return "Traceback (most recent call last)" in text


def classify_cli(case: CliCase, run: Run, changed: list[str]) -> str:
    """The class of one command-line run (module docstring)."""
    err = run.stderr.decode("utf-8", "replace")
    out = run.stdout.decode("utf-8", "replace")
    if run.status is None:
        return "hang" if run.timed_out else "not_started"
    if "panicked at" in err or "PanicException" in err:
        return "panic"
    if _has_traceback(err):
        return "traceback"
    if os.WIFSIGNALED(run.status):
        sig = os.WTERMSIG(run.status)
        if not (case.pipe and sig == signal.SIGPIPE):
            return "signal"
    if run.maxrss_kb > RSS_LIMIT_KB:
        return "rss"
    if changed:
        return "overwritten"
    rc = os.waitstatus_to_exitcode(run.status)
    if case.pipe and rc in (0, 141, -signal.SIGPIPE):
        return "ok"
    if rc == 0:
        return "accepted" if case.expect == "error" else "ok"
    if case.expect == "ok":
        return "refused"
    if rc == 2 and "error:" not in err:
        return "unclear_error"
    if rc not in (1, 2) or not (err.strip() or out.strip()):
        return "unclear_error"
    return "clean_error"


def _digest(path: str) -> str | None:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def _cli_command() -> list[str]:
    exe = Path(sys.executable).parent / "startrack"
    return [os.fspath(exe)] if exe.exists() else [sys.executable, "-m", "startrack.cli.main"]


def _env(root: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["MPLCONFIGDIR"] = os.fspath(root / "mpl")
    env["MPLBACKEND"] = "Agg"
    env.pop("PYTHONWARNINGS", None)
    (root / "mpl").mkdir(exist_ok=True)
    return env


def _lines(b: bytes, n: int = 6, width: int = 300) -> list[str]:
    text = b.decode("utf-8", "replace")
    lines = [ln[:width] for ln in text.splitlines() if ln.strip()]
    if len(lines) > n:  # a traceback's last lines say the most
        lines = lines[:2] + ["..."] + lines[-(n - 3):]
    return lines


def run_cli_cases(cases: list[CliCase], root: Path, verbose: bool) -> list[dict[str, Any]]:
    cmd = _cli_command()
    env = _env(root)
    results = []
    for k, case in enumerate(cases):
        before = {g: _digest(g) for g in case.guards}
        run = run_child(cmd + case.argv, env, pipe=case.pipe, nobody=case.nobody,
                        cwd=os.fspath(root / "in" / "out"))
        changed = [g for g, d in before.items() if _digest(g) != d]
        cls = classify_cli(case, run, changed)
        rc = None if run.status is None else os.waitstatus_to_exitcode(run.status)
        r = {"id": case.id, "category": case.category, "argv": ["startrack", *case.argv], "class": cls, "rc": rc,
             "wall_s": round(run.wall_s, 3), "maxrss_mb": round(run.maxrss_kb / 1024, 1), "expect": case.expect,
             "stderr": _lines(run.stderr), "stdout": _lines(run.stdout, 3), "changed": changed,
             "warnings": "Warning" in run.stderr.decode("utf-8", "replace")}
        results.append(r)
        if verbose or cls not in CLEAN_CLI:
            print(f"[cli {k + 1}/{len(cases)}] {cls:13s} {run.wall_s:6.2f}s {r['maxrss_mb']:7.1f}MB {case.id} "
                  f"{' '.join(case.argv)[:150]!r}", flush=True)
            if cls not in CLEAN_CLI:
                for line in r["stderr"][-3:]:
                    print(f"      {line}", flush=True)
    return results


def _api_worker(root: Path, seed: int, ids: list[str], progress: Path) -> None:
    """Runs the API cases ``ids`` in this process, one JSON line per event in ``progress``."""
    import warnings

    warnings.simplefilter("ignore")
    files = _load_files(root)
    by_id = {c.id: c for c in api_cases(files)}
    from startrack.errors import StartrackError

    with progress.open("a", buffering=1) as log:
        for cid in ids:
            case = by_id[cid]
            log.write(json.dumps({"start": cid}) + "\n")
            t0 = time.monotonic()
            rec: dict[str, Any] = {"id": cid}
            try:
                case.fn()
                rec["outcome"] = "returned"
            except BaseException as e:  # noqa: BLE001 - the point is to see everything
                msg = str(e)
                rec.update(outcome="raised", exc_type=f"{type(e).__module__}.{type(e).__qualname__}",
                           typed=isinstance(e, StartrackError), os_error=isinstance(e, OSError),
                           message=msg[:400] + ("..." if len(msg) > 400 else ""))
                rec["named"] = any(n.lower() in msg.lower() for n in case.names)
                if isinstance(e, OSError) and e.filename is not None:
                    rec["named"] = rec["named"] or any(n.lower() in os.fspath(e.filename).lower() for n in case.names)
            rec["wall_s"] = round(time.monotonic() - t0, 3)
            rec["maxrss_kb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            log.write(json.dumps(rec) + "\n")


def classify_api(case: ApiCase, rec: dict[str, Any]) -> str:
    if rec.get("outcome") in ("signal", "hang", "died"):
        return "signal" if rec["outcome"] != "hang" else "hang"
    if rec.get("rss_exceeded"):
        return "rss"
    if rec["outcome"] == "returned":
        return "accepted" if case.expect == "error" else "ok"
    if rec["typed"]:
        return "typed" if rec["named"] else "typed_unnamed"
    if rec["os_error"]:
        return "os_error" if rec["named"] else "untyped"
    return "untyped"


def run_api_cases(cases: list[ApiCase], root: Path, seed: int, verbose: bool, batch: int = 60) -> list[dict[str, Any]]:
    env = _env(root)
    by_id = {c.id: c for c in cases}
    pending = [c.id for c in cases]
    records: dict[str, dict[str, Any]] = {}
    batch_rss: list[tuple[int, list[str]]] = []
    n_worker = 0
    while pending:
        ids, pending = pending[:batch], pending[batch:]
        while ids:
            n_worker += 1
            progress = root / f"api_progress_{n_worker}.jsonl"
            argv = [sys.executable, os.fspath(Path(__file__).resolve()), "--worker", os.fspath(root), "--seed",
                    str(seed), "--worker-progress", os.fspath(progress), "--worker-ids", ",".join(ids)]
            t0 = time.monotonic()
            with tempfile.TemporaryFile() as err:
                proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=err, stderr=err, env=env,
                                        start_new_session=True, preexec_fn=_limits)
                current: str | None = None  # the case running now, and when this process first saw it start
                current_since = time.monotonic()
                hung = False
                while True:
                    pid, status, ru = os.wait4(proc.pid, os.WNOHANG)
                    running = None
                    for line in progress.read_text().splitlines() if progress.exists() else []:
                        try:
                            ev = json.loads(line)
                        except json.JSONDecodeError:  # a line being written
                            continue
                        if "start" in ev:
                            running = ev["start"]
                        else:
                            records[ev["id"]] = ev
                            running = None
                    if running != current:
                        current, current_since = running, time.monotonic()
                    if pid:
                        break
                    if current is not None and time.monotonic() - current_since > TIMEOUT_S:
                        os.killpg(proc.pid, signal.SIGKILL)
                        _, status, ru = os.wait4(proc.pid, 0)
                        hung = True
                        break
                    time.sleep(0.05)
                proc.returncode = os.waitstatus_to_exitcode(status)
                err.seek(0)
                err_text = err.read()
            batch_rss.append((int(ru.ru_maxrss), list(ids)))
            finished = [i for i in ids if i in records]
            rest = [i for i in ids if i not in records]
            if rest and not hung and os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0:
                raise RuntimeError(f"API worker exited without running {rest[:3]}...")
            if rest:  # the first unfinished case killed or stalled the worker
                culprit = rest[0]
                outcome = "hang" if hung else ("signal" if os.WIFSIGNALED(status) else "died")
                records[culprit] = {"id": culprit, "outcome": outcome, "rc": os.waitstatus_to_exitcode(status),
                                    "wall_s": round(time.monotonic() - t0, 3), "maxrss_kb": int(ru.ru_maxrss),
                                    "stderr": _lines(err_text, 8)}
                if not finished and outcome == "died" and "Traceback" in err_text.decode("utf-8", "replace") and \
                        "api_cases" in err_text.decode("utf-8", "replace"):
                    raise RuntimeError("the API worker cannot build its cases:\n" + err_text.decode())
                rest = rest[1:]
            ids = rest
    # Per-case RSS: a case whose own run took the worker's peak past the limit.
    out = []
    prev_rss = 0
    for c in cases:
        rec = records[c.id]
        rss = int(rec.get("maxrss_kb", 0))
        if rss > RSS_LIMIT_KB and prev_rss <= RSS_LIMIT_KB:
            rec["rss_exceeded"] = True
        prev_rss = rss if rec.get("outcome") in ("returned", "raised") else 0
        cls = classify_api(c, rec)
        r = {"id": c.id, "category": c.category, "call": c.call, "layer": c.layer, "class": cls,
             "exc_type": rec.get("exc_type"),
             "message": rec.get("message"), "wall_s": rec.get("wall_s"), "maxrss_mb": round(rss / 1024, 1),
             "expect": c.expect, "names": list(c.names)}
        if "stderr" in rec:
            r["stderr"] = rec["stderr"]
        out.append(r)
        if verbose or cls not in CLEAN_API:
            print(f"[api] {cls:13s} {c.id} {c.call[:100]} -> {rec.get('exc_type')}: {str(rec.get('message'))[:140]}",
                  flush=True)
    return out


def _save_files(files: Files) -> None:
    doc = {"paths": {k: os.fspath(v) for k, v in files.paths.items()}, "images": files.images, "csvs": files.csvs,
           "tomls": files.tomls, "npys": files.npys, "track_dirs": files.track_dirs, "catalogs": files.catalogs,
           "heavy": sorted(files.heavy)}
    (files.root.parent / "files.json").write_text(json.dumps(doc))


def _load_files(root: Path) -> Files:
    doc = json.loads((root / "files.json").read_text())
    f = Files(root / "in", {k: Path(v) for k, v in doc["paths"].items()}, doc["images"], doc["csvs"], doc["tomls"],
              doc["npys"], doc["track_dirs"], doc["catalogs"], set(doc["heavy"]))
    return f


# ==== selection, report ===========================================================================================

def quick_slice(items: list[Any], n: int, seed: int) -> list[Any]:
    """About ``n`` light cases: the first of every category, then a seeded sample of the rest."""
    light = [c for c in items if not c.heavy]
    firsts: dict[str, Any] = {}
    for c in light:
        firsts.setdefault(c.category, c)
    chosen = {c.id for c in firsts.values()}
    rest = [c for c in light if c.id not in chosen]
    rng = random.Random(seed)
    chosen |= {c.id for c in rng.sample(rest, max(0, min(len(rest), n - len(chosen))))}
    return [c for c in items if c.id in chosen]


def summarise(results: list[dict[str, Any]], clean: tuple[str, ...], wall_s: float) -> dict[str, Any]:
    by_class = Counter(r["class"] for r in results)
    by_cat: dict[str, Counter[str]] = defaultdict(Counter)
    for r in results:
        by_cat[r["category"]][r["class"]] += 1
    peak = max(results, key=lambda r: r["maxrss_mb"] or 0) if results else None
    slow = sorted(results, key=lambda r: -(r["wall_s"] or 0))[:5]
    non_clean = [r for r in results if r["class"] not in clean]
    return {
        "n": len(results),
        "by_class": dict(sorted(by_class.items())),
        "non_clean_by_layer": dict(Counter(r.get("layer", "cli") for r in non_clean)),
        "non_clean_by_exception": dict(Counter(f"{r['class']}: {r.get('exc_type')}" for r in non_clean if "call" in r)),
        "by_category": {k: dict(sorted(v.items())) for k, v in sorted(by_cat.items())},
        "non_clean": non_clean,
        "max_peak_rss_mb": peak["maxrss_mb"] if peak else None,
        "max_peak_rss_case": (peak.get("argv") or peak.get("call")) if peak else None,
        "slowest": [{"id": r["id"], "wall_s": r["wall_s"], "what": r.get("argv") or r.get("call")} for r in slow],
        "largest_rss": [{"id": r["id"], "maxrss_mb": r["maxrss_mb"], "what": r.get("argv") or r.get("call")}
                        for r in sorted(results, key=lambda r: -(r["maxrss_mb"] or 0))[:5]],
        "wall_s": round(wall_s, 1),
    }


def _git_commit() -> str | None:
    try:
        return subprocess.run(["git", "-C", os.fspath(REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="the CI slice: ~40 CLI runs and ~40 API cases")
    ap.add_argument("--seed", type=int, default=12)
    ap.add_argument("--only", choices=("cli", "api"), default=None)
    ap.add_argument("--match", default=None, help="only the cases whose id or command contains this text")
    ap.add_argument("--out", type=Path, default=None, help=f"results JSON (default {RESULTS.relative_to(REPO)}; "
                                                           "--quick and --match print only unless given)")
    ap.add_argument("--keep", type=Path, default=None, help="generate the inputs here and keep them")
    ap.add_argument("--list", action="store_true", help="list the cases and exit")
    ap.add_argument("-v", "--verbose", action="store_true")
    ap.add_argument("--worker", type=Path, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--worker-progress", type=Path, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--worker-ids", default="", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker is not None:
        _api_worker(args.worker, args.seed, args.worker_ids.split(","), args.worker_progress)
        return 0

    t_start = time.monotonic()
    if args.keep is not None:
        if args.keep.exists():
            shutil.rmtree(args.keep, onerror=lambda fn, p, e: (os.chmod(os.path.dirname(p), 0o700), fn(p)))
        args.keep.mkdir(parents=True)
        root = args.keep.resolve()
        cleanup = None
    else:
        cleanup = tempfile.TemporaryDirectory(prefix="startrack-hostile-")
        root = Path(cleanup.name)
    root.chmod(0o755)
    try:
        files = make_files(root, args.seed, heavy=not args.quick)
        _save_files(files)
        t_gen = time.monotonic() - t_start
        cli = [] if args.only == "api" else [c for c in cli_cases(files) if not c.heavy or not args.quick]
        api = [] if args.only == "cli" else [c for c in api_cases(files) if not c.heavy or not args.quick]
        if args.quick:
            cli, api = quick_slice(cli, 40, args.seed), quick_slice(api, 40, args.seed)
        if args.match:
            cli = [c for c in cli if args.match in c.id or args.match in " ".join(c.argv)]
            api = [c for c in api if args.match in c.id or args.match in c.call]
        if args.list:
            for c in cli:
                print(f"{c.id:20s} startrack {' '.join(c.argv)[:160]}")
            for c in api:
                print(f"{c.id:30s} {c.call[:160]}")
            print(f"{len(cli)} CLI runs, {len(api)} API cases; by category:")
            for cat, n in sorted(Counter(c.category for c in [*cli, *api]).items()):
                print(f"  {cat:28s} {n}")
            return 0
        print(f"inputs generated in {t_gen:.1f} s under {root}; {len(cli)} CLI runs, {len(api)} API cases", flush=True)
        t0 = time.monotonic()
        cli_res = run_cli_cases(cli, root, args.verbose)
        t_cli = time.monotonic() - t0
        t0 = time.monotonic()
        api_res = run_api_cases(api, root, args.seed, args.verbose)
        t_api = time.monotonic() - t0
    finally:
        if cleanup is not None:
            for dirpath, dirnames, _ in os.walk(root):
                for d in dirnames:
                    try:
                        os.chmod(os.path.join(dirpath, d), 0o755)
                    except OSError:
                        pass
            cleanup.cleanup()
    root_s = os.fspath(root)

    def scrub(x: Any) -> Any:
        if isinstance(x, str):
            return x.replace(root_s, "$T")
        if isinstance(x, list):
            return [scrub(v) for v in x]
        if isinstance(x, dict):
            return {k: scrub(v) for k, v in x.items()}
        return x

    report = {
        "suite": "scripts/hostile_suite.py",
        "mode": "quick" if args.quick else ("subset" if args.match or args.only else "full"),
        "seed": args.seed,
        "commit": _git_commit(),
        "date_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "machine": {"cpus": os.cpu_count(), "uid": os.getuid()},
        "limits": {"timeout_s": TIMEOUT_S, "rss_limit_mb": RSS_LIMIT_KB // 1024,
                   "address_space_cap_mb": AS_LIMIT_BYTES >> 20},
        "cli": summarise(cli_res, CLEAN_CLI, t_cli),
        "api": summarise(api_res, CLEAN_API, t_api),
        "generate_s": round(t_gen, 1),
        "total_wall_s": round(time.monotonic() - t_start, 1),
    }
    report = scrub(report)
    report["clean"] = not report["cli"]["non_clean"] and not report["api"]["non_clean"]
    out = args.out if args.out is not None else (RESULTS if report["mode"] == "full" else None)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(report, indent=1, ensure_ascii=False) + "\n")
    for part in ("cli", "api"):
        s = report[part]
        print(f"{part}: {s['n']} cases, {s['by_class']}, max peak RSS {s['max_peak_rss_mb']} MB, {s['wall_s']} s")
    print(f"total {report['total_wall_s']} s; {'clean' if report['clean'] else 'NOT clean'}"
          + (f"; wrote {out}" if out is not None else ""))
    return 0 if report["clean"] else 1


if __name__ == "__main__":
    sys.exit(main())
