"""Reading camera frames from image files into 2-D numpy arrays for :func:`startrack._core.detect_stars`.

Formats: FITS (``.fits``, ``.fit``, ``.fts``, optionally ``.gz``; via astropy), TIFF 8/16-bit, PNG, JPEG and
BMP (via Pillow). The result is a 2-D array ``(rows, columns)`` in the file's own units (DN), in one of the
dtypes the detector reads in place: ``uint8`` and ``uint16`` are kept; other integer data become ``uint16``
when they fit, else ``float32``; floats stay ``float32``/``float64``. Byte order is made native.

Colour to grey: a weighted sum of the channels with the ITU-R BT.601 luma weights :data:`GREY_WEIGHTS`
``(0.299, 0.587, 0.114)`` for (R, G, B), applied to the stored values as they are (no gamma decoding), giving
``float32``. An alpha channel is dropped; palette images are expanded first. Colour FITS cubes are accepted
with the channel axis first, ``(3, rows, columns)``.

Caveats: JPEG frames carry compression blocks and a gamma curve, so their DN are neither linear nor
independent between pixels; detection works, photometry is approximate. Pillow cannot read 16-bit-per-channel
colour TIFFs faithfully (it reduces them to 8 bits or refuses them).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from startrack.errors import ImageFileError

#: Luma weights (R, G, B) of ITU-R BT.601, used to turn colour frames into grey.
GREY_WEIGHTS: tuple[float, float, float] = (0.299, 0.587, 0.114)

_FITS_SUFFIXES = (".fits", ".fit", ".fts", ".fits.gz", ".fit.gz", ".fts.gz")
_PILLOW_SUFFIXES = (".tif", ".tiff", ".png", ".jpg", ".jpeg", ".bmp")
#: File-name endings :func:`load_image` accepts.
SUPPORTED_SUFFIXES: tuple[str, ...] = _FITS_SUFFIXES + _PILLOW_SUFFIXES


@dataclass(frozen=True)
class LoadedImage:
    """A frame read from a file.

    Attributes
    ----------
    pixels : numpy.ndarray, shape (rows, columns)
        The grey frame, DN, dtype uint8, uint16, float32 or float64.
    saturation_dn : float or None
        The level at which the stored values clip (255 for 8-bit files, 65535 for 16-bit), or None when the
        format has no fixed ceiling (float data).
    channels : int
        Number of colour channels in the file (1 for grey; alpha not counted).
    format : str
        ``"fits"``, ``"tiff"``, ``"png"``, ``"jpeg"`` or ``"bmp"``.
    """

    pixels: npt.NDArray[np.generic]
    saturation_dn: float | None
    channels: int
    format: str


def to_grey(array: npt.NDArray[np.generic], *, channel_axis: int = -1) -> npt.NDArray[np.generic]:
    """Returns a 2-D grey frame from a 2-D grey or 3-D colour array.

    Parameters
    ----------
    array : numpy.ndarray, shape (rows, columns) or with 1, 2 (grey + alpha), 3 (RGB) or 4 (RGBA) channels
        along ``channel_axis``.

    Returns
    -------
    numpy.ndarray, shape (rows, columns): the input when already 2-D, else float32 luma
    (:data:`GREY_WEIGHTS`).

    Raises
    ------
    ImageFileError
        For other shapes or channel counts.
    """
    a = np.asarray(array)
    if a.ndim == 2:
        return a
    if a.ndim != 3:
        raise ImageFileError(f"image has {a.ndim} dimensions (shape {a.shape}); expected 2 (grey) or 3 (colour)")
    a = np.moveaxis(a, channel_axis, -1)
    n = a.shape[-1]
    if n in (1, 2):
        return np.ascontiguousarray(a[..., 0])
    if n in (3, 4):
        w = np.asarray(GREY_WEIGHTS, dtype=np.float64)
        return np.ascontiguousarray((a[..., :3].astype(np.float64) @ w).astype(np.float32))
    raise ImageFileError(f"image has {n} channels (shape {a.shape}); supported: 1, 2 (grey+alpha), 3 (RGB), 4 (RGBA)")


def _normalise(a: npt.NDArray[np.generic]) -> npt.NDArray[np.generic]:
    """Native byte order and a dtype the detector reads (uint8, uint16, float32, float64)."""
    a = np.asarray(a)
    if a.dtype.byteorder not in ("=", "|"):
        a = a.astype(a.dtype.newbyteorder("="))
    if a.dtype in (np.uint8, np.uint16, np.float32, np.float64):
        return np.ascontiguousarray(a)
    if a.dtype == np.bool_:
        return np.ascontiguousarray(a.astype(np.uint8) * 255)
    if np.issubdtype(a.dtype, np.integer):
        if a.size and a.min() >= 0 and a.max() <= 65535:
            return np.ascontiguousarray(a.astype(np.uint16))
        return np.ascontiguousarray(a.astype(np.float32))
    if np.issubdtype(a.dtype, np.floating):
        return np.ascontiguousarray(a.astype(np.float32 if a.dtype.itemsize <= 4 else np.float64))
    raise ImageFileError(f"unsupported pixel type {a.dtype}")


def _saturation(a: npt.NDArray[np.generic]) -> float | None:
    if a.dtype == np.uint8:
        return 255.0
    if a.dtype == np.uint16:
        return 65535.0
    return None


def _check_size(path: Path, width_px: int, height_px: int) -> None:
    """Refuses a frame larger than the core accepts (``startrack._core.MAX_FRAME_PX``, 100 Mpx), from its header,
    before any pixel is decoded: a small file can claim a huge image."""
    from startrack._core import MAX_FRAME_PX

    if width_px * height_px > MAX_FRAME_PX:
        raise ImageFileError(f"{path}: the header claims {width_px} x {height_px} pixels; at most {MAX_FRAME_PX} "
                             "(100 Mpx) are read")


#: The pixel types FITS defines (BITPIX): 8, 16, 32, 64-bit integers and 32, 64-bit floats.
_FITS_BITPIX = (8, 16, 32, 64, -32, -64)


#: The FITS standard's largest NAXIS.
_FITS_MAX_NAXIS = 999
#: How much of a FITS file (decompressed) :func:`_check_raw_naxis` scans for NAXIS cards.
_RAW_SCAN_BYTES = 1 << 20


def _check_raw_naxis(path: Path) -> None:
    """Refuses a NAXIS card beyond the standard's 999 axes in the file's first megabyte, before astropy parses it:
    astropy works through every axis a header claims, so ``NAXIS = 2147483647`` in a 3 KB file takes hours."""
    import gzip

    try:
        with path.open("rb") as fh:
            gz = fh.read(2) == b"\x1f\x8b"
        with (gzip.open(path, "rb") if gz else path.open("rb")) as fh:
            head = fh.read(_RAW_SCAN_BYTES)
    except Exception:  # an unreadable or broken stream: astropy's own error names it
        return
    for off in range(0, len(head) - 79, 80):
        card = head[off : off + 80]
        if card[:10] != b"NAXIS   = ":
            continue
        try:
            n = int(card[10:].split(b"/")[0].strip())
        except ValueError:
            continue
        if not 0 <= n <= _FITS_MAX_NAXIS:
            raise ImageFileError(f"{path}: FITS header NAXIS = {n}; must be 0..={_FITS_MAX_NAXIS}")


def _check_fits_header(path: Path, number: int, header: object) -> None:
    """Refuses an HDU whose header claims a pixel type FITS does not define, a negative axis or more pixels than
    the core accepts, before its data are decoded."""
    get = header.get  # type: ignore[attr-defined]
    ndim = int(get("NAXIS", 0) or 0)
    if not 0 <= ndim <= _FITS_MAX_NAXIS:
        raise ImageFileError(f"{path}: FITS HDU {number}: header NAXIS = {ndim}; must be 0..={_FITS_MAX_NAXIS}")
    naxis = [int(get(f"NAXIS{k}", 0) or 0) for k in range(1, ndim + 1)]
    if ndim == 0:
        return
    # Every BITPIX card: astropy reads the pixel type from a repeated card, not the first one.
    for bitpix in [c.value for c in header.cards if c.keyword == "BITPIX"] or [None]:  # type: ignore[attr-defined]
        if isinstance(bitpix, bool) or bitpix not in _FITS_BITPIX:
            raise ImageFileError(f"{path}: FITS HDU {number}: header BITPIX = {bitpix!r}; must be one of "
                                 f"{', '.join(map(str, _FITS_BITPIX))}")
    for k, n in enumerate(naxis, start=1):
        if n < 0:
            raise ImageFileError(f"{path}: FITS HDU {number}: header NAXIS{k} = {n}; must be >= 0")
    if len(naxis) >= 2:
        _check_size(path, naxis[0], math.prod(naxis[1:]))


def _fits_data(path: Path) -> npt.NDArray[np.generic]:
    """The data of the first FITS HDU holding an image of 2 or more axes, after its header checks.

    astropy raises many exception types on a corrupted file (``KeyError`` or ``AttributeError`` from a broken
    header, ``zlib.error`` or ``EOFError`` from content it took for gzip by its magic bytes, ``MemoryError``, ...),
    so everything it raises here is the file's fault: :class:`ImageFileError` naming the file. Only the astropy
    calls are inside that net; what this module does with the array is outside it.
    """
    from astropy.io import fits

    _check_raw_naxis(path)
    try:
        with fits.open(path, memmap=False) as hdul:
            for number, hdu in enumerate(hdul):
                _check_fits_header(path, number, hdu.header)
                data = hdu.data
                if data is not None and hasattr(data, "ndim") and data.ndim >= 2:
                    return np.array(data)
    except ImageFileError:
        raise
    except KeyError as err:  # astropy looks up a card the header lacks
        raise ImageFileError(f"{path}: cannot read as FITS: the header lacks the keyword {err}") from err
    except Exception as err:
        raise ImageFileError(f"{path}: cannot read as FITS: {type(err).__name__}: {err}") from err
    raise ImageFileError(f"{path}: no image data in any FITS HDU")


def _load_fits(path: Path) -> LoadedImage:
    data = _fits_data(path)
    if data.ndim == 2:
        px = _normalise(data)
        return LoadedImage(px, _saturation(px), 1, "fits")
    if data.ndim == 3 and data.shape[0] in (1, 3, 4):
        grey = to_grey(data, channel_axis=0)
        px = _normalise(grey)
        return LoadedImage(px, _saturation(px) if data.shape[0] == 1 else None, int(min(data.shape[0], 3)), "fits")
    raise ImageFileError(f"{path}: FITS image has shape {data.shape}; expected (rows, columns) or (3, rows, columns)")


def _pillow_data(path: Path, fmt: str) -> tuple[npt.NDArray[np.generic], str]:
    """The pixels of an image file (Pillow) and its mode, palette and exotic modes converted.

    As for FITS, whatever Pillow raises on a corrupted file becomes :class:`ImageFileError` naming the file.
    """
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            _check_size(path, *im.size)
            im.load()
            mode = im.mode
            if mode == "P":
                im = im.convert("RGBA" if "transparency" in im.info else "RGB")
                mode = im.mode
            elif mode == "CMYK" or mode == "YCbCr" or mode == "LAB" or mode == "HSV":
                im = im.convert("RGB")
                mode = "RGB"
            elif mode == "1":
                im = im.convert("L")
                mode = "L"
            elif mode == "PA":
                im = im.convert("RGBA")
                mode = "RGBA"
            return np.array(im), mode
    except ImageFileError:
        raise
    except UnidentifiedImageError as err:
        raise ImageFileError(f"{path}: not a readable {fmt.upper()} image ({err})") from err
    except Image.DecompressionBombError as err:  # Pillow refuses at open, before our own check can see the size
        raise ImageFileError(f"{path}: the header claims too many pixels; at most 100 Mpx are read ({err})") from err
    except Exception as err:
        raise ImageFileError(f"{path}: cannot read: {type(err).__name__}: {err}") from err


def _load_pillow(path: Path, fmt: str) -> LoadedImage:
    a, mode = _pillow_data(path, fmt)
    channels = {"L": 1, "I": 1, "F": 1, "LA": 1, "RGB": 3, "RGBA": 3, "RGBX": 3}.get(mode)
    if mode.startswith("I;16"):
        channels = 1
        a = a.astype(np.uint16)
    if channels is None:
        raise ImageFileError(f"{path}: unsupported image mode {mode!r} (supported: grey 8/16-bit, float, RGB, RGBA)")
    if a.ndim == 3 and a.shape[-1] > 4:
        raise ImageFileError(f"{path}: {a.shape[-1]} channels; supported: 1-4")
    grey = to_grey(a)
    px = _normalise(grey)
    sat = _saturation(px)
    if channels == 3 and np.asarray(a).dtype == np.uint8:
        sat = 255.0
    return LoadedImage(px, sat, channels, fmt)


def load_image(path: str | Path) -> LoadedImage:
    """Reads an image file into a grey 2-D frame.

    Parameters
    ----------
    path : str or Path
        A FITS, TIFF, PNG, JPEG or BMP file (chosen by the file-name ending, see :data:`SUPPORTED_SUFFIXES`).

    Returns
    -------
    LoadedImage

    Raises
    ------
    ImageFileError
        Missing file, unsupported ending or pixel layout, unreadable content.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise ImageFileError(f"invalid image path = {path!r:.60}: must be a str or os.PathLike")
    p = Path(path)
    name = p.name.lower()
    if not p.is_file():
        raise ImageFileError(f"{p}: no such file")
    loaded = None
    if name.endswith(_FITS_SUFFIXES):
        loaded = _load_fits(p)
    for suffix, fmt in ((".tif", "tiff"), (".tiff", "tiff"), (".png", "png"), (".jpg", "jpeg"), (".jpeg", "jpeg"), (".bmp", "bmp")):
        if loaded is None and name.endswith(suffix):
            loaded = _load_pillow(p, fmt)
    if loaded is not None:
        if loaded.pixels.size == 0:  # a FITS axis of length 0
            raise ImageFileError(f"{p}: the image has no pixels ({loaded.pixels.shape[1]} x {loaded.pixels.shape[0]})")
        return loaded
    raise ImageFileError(f"{p}: unsupported image format {p.suffix!r}; supported: {', '.join(SUPPORTED_SUFFIXES)}")


def read_npy_frame(path: str | Path) -> npt.NDArray[np.generic]:
    """Reads a frame saved with ``numpy.save``: a 2-D array of unsigned or signed integers or floats.

    The header is checked before any data is read (a 100-byte file can claim 10^10 pixels): its version, a
    numeric non-structured dtype, two axes, at most ``startrack._core.MAX_FRAME_PX`` pixels. Pickled (object)
    arrays are never loaded. The pixels are returned in their (row, column) order, in a dtype the detector reads as :func:`load_image` gives
    them (native byte order; other integers as uint16 when they fit, else float32; float16 as float32).

    Raises
    ------
    ImageFileError
        Naming the file: missing, not an ``.npy`` file, a truncated one, or a header that is not a 2-D numeric
        frame of at most 100 Mpx.
    """
    from numpy.lib import format as npy

    from startrack._core import MAX_FRAME_PX

    p = Path(path)
    if not p.is_file():
        raise ImageFileError(f"{p}: no such file")
    try:
        with p.open("rb") as fh:
            version = npy.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = npy.read_array_header_1_0(fh)
            elif version == (2, 0):
                shape, _, dtype = npy.read_array_header_2_0(fh)
            else:
                raise ImageFileError(f"{p}: .npy format version {version[0]}.{version[1]}; 1.0 and 2.0 are read")
    except ImageFileError:
        raise
    except (ValueError, OSError, EOFError, SyntaxError) as e:
        raise ImageFileError(f"{p}: not a readable .npy array: {e}") from None
    if dtype.hasobject or dtype.names is not None or dtype.kind not in "uif" or len(shape) != 2 or min(shape) < 0:
        raise ImageFileError(f"{p}: a frame must be a 2-D numeric array, got {dtype} of shape {shape}")
    if math.prod(shape) > MAX_FRAME_PX:
        raise ImageFileError(f"{p}: the header claims {shape[1]} x {shape[0]} pixels; at most {MAX_FRAME_PX} "
                             "(100 Mpx) are read")
    try:
        a = np.load(p, allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        raise ImageFileError(f"{p}: not a readable .npy array: {e}") from None
    return _normalise(a)


def read_image(path: str | Path) -> npt.NDArray[np.generic]:
    """Reads an image file into a grey 2-D numpy array ``(rows, columns)`` (see :func:`load_image`)."""
    return load_image(path).pixels


__all__ = ["GREY_WEIGHTS", "SUPPORTED_SUFFIXES", "LoadedImage", "load_image", "read_image", "read_npy_frame",
           "to_grey"]
