"""Camera description files (TOML, units in the key names) and the built-in default camera.

The camera model itself (pixel <-> ray, distortion, tilt) is the Rust core's :class:`startrack._core.Camera`;
this module only reads and writes the files that describe a camera, and keeps the physical parameters the model
does not need (pixel pitch, focal length in mm, aperture) for radiometry. Format (``docs/camera.md``)::

    [sensor]
    width_px = 1024            # required, integer > 0
    height_px = 1024           # required, integer > 0
    pixel_pitch_um = 5.5       # required with focal_length_mm, else optional

    [optics]
    focal_length_mm = 20.0     # exactly one of focal_length_mm and focal_length_px
    aperture_diameter_mm = 14.3          # optional (radiometry)
    passband_nm = [400.0, 800.0]         # optional (radiometry), default 400-800 nm
    transmission = 0.8                   # optional (radiometry), default 1
    principal_point_px = [512.0, 512.0]  # optional, default the sensor centre
    k1 = 0.0                   # optional Brown-Conrady coefficients (OpenCV convention), default 0
    k2 = 0.0
    k3 = 0.0
    p1 = 0.0
    p2 = 0.0
    tilt_x_deg = 0.0           # optional focal-plane tilt about camera X and Y, default 0
    tilt_y_deg = 0.0

The radiometric keys (aperture, passband, transmission) and the ``[detector]``, ``[exposure]`` and ``[design]``
sections are read by :mod:`startrack.sensor`. Any other top-level section or key (``[detector]`` included) is kept
unchanged in
:attr:`CameraDescription.extra` and written back by :func:`camera_to_toml`; an unknown key *inside* ``[sensor]`` or
``[optics]`` is an error (it is most likely a typo).

Errors: a missing file raises :class:`FileNotFoundError` naming the file; invalid TOML, a missing, unknown, mistyped
or out-of-range key raises :class:`startrack.errors.InvalidParameterError` naming the file and the key.
"""

from __future__ import annotations

import datetime
import errno
import json
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from os import PathLike
from pathlib import Path
from typing import Any

from startrack._core import Camera, InvalidParameterError

__all__ = [
    "CameraDescription",
    "camera_to_toml",
    "default_camera",
    "description_from_dict",
    "load_camera",
    "save_camera",
]

SENSOR_KEYS = ("width_px", "height_px", "pixel_pitch_um")
OPTICS_KEYS = (
    "focal_length_mm",
    "focal_length_px",
    "aperture_diameter_mm",
    "passband_nm",
    "transmission",
    "principal_point_px",
    "k1",
    "k2",
    "k3",
    "p1",
    "p2",
    "tilt_x_deg",
    "tilt_y_deg",
)
_DISTORTION_KEYS = ("k1", "k2", "k3", "p1", "p2")

# Core field names (in the messages of startrack._core.Camera) -> the file's keys.
_CORE_FIELD_TO_KEY = {
    "width_px": "[sensor] width_px",
    "height_px": "[sensor] height_px",
    "principal_point_px.x": "[optics] principal_point_px",
    "principal_point_px.y": "[optics] principal_point_px",
    "k1": "[optics] k1",
    "k2": "[optics] k2",
    "k3": "[optics] k3",
    "p1": "[optics] p1",
    "p2": "[optics] p2",
    "tilt.about_x_rad": "[optics] tilt_x_deg",
    "tilt.about_y_rad": "[optics] tilt_y_deg",
    "tilt": "[optics] tilt_x_deg / tilt_y_deg",
    "distortion": "[optics] k1..p2",
}

_SECTION_OF = {**{k: "sensor" for k in SENSOR_KEYS}, **{k: "optics" for k in OPTICS_KEYS}}


@dataclass(frozen=True)
class CameraDescription:
    """A camera as described in a TOML file: the parsed fields, as given, and the Rust camera model they define.

    Construct with keywords (exactly one of ``focal_length_mm`` and ``focal_length_px``); validation happens at
    construction, and ``dataclasses.replace(desc, k1=0.01)`` gives a new, re-validated description.

    Attributes
    ----------
    width_px, height_px : int
        Sensor size, pixels.
    pixel_pitch_um : float or None
        Pixel pitch, micrometres (required with ``focal_length_mm``).
    focal_length_mm : float or None
        Focal length, millimetres, if given in mm.
    focal_length_px : float or None
        Focal length, pixels, if given in pixels.
    aperture_diameter_mm : float or None
        Entrance-pupil diameter, millimetres (for radiometry; unused by the geometric model).
    passband_nm : tuple[float, float] or None
        Optics passband ``(lo, hi)``, nm (radiometry; ranges checked by :mod:`startrack.sensor`).
    transmission : float or None
        Optics transmission in the band (radiometry; range checked by :mod:`startrack.sensor`).
    principal_point_px : tuple[float, float] or None
        ``(x0, y0)``, pixels; None for the sensor centre.
    k1, k2, k3, p1, p2 : float
        Brown-Conrady distortion coefficients (OpenCV convention, normalised coordinates).
    tilt_x_deg, tilt_y_deg : float
        Focal-plane tilt about camera X and Y, degrees.
    extra : Mapping[str, Any]
        Every other top-level section or key of the file, unchanged (e.g. ``extra["detector"]``).
    source : str or None
        The file it was read from (for messages; not compared).
    camera : startrack._core.Camera
        The validated camera model (derived; not compared: equal fields give equal cameras).
    """

    width_px: int
    height_px: int
    pixel_pitch_um: float | None = None
    focal_length_mm: float | None = None
    focal_length_px: float | None = None
    aperture_diameter_mm: float | None = None
    passband_nm: tuple[float, float] | None = None
    transmission: float | None = None
    principal_point_px: tuple[float, float] | None = None
    k1: float = 0.0
    k2: float = 0.0
    k3: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    tilt_x_deg: float = 0.0
    tilt_y_deg: float = 0.0
    extra: Mapping[str, Any] = field(default_factory=dict)
    source: str | None = field(default=None, compare=False)
    camera: Camera = field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        where = self.source if self.source is not None else "camera description"

        def fail(key: str, msg: str) -> InvalidParameterError:
            return InvalidParameterError(f"{where}: [{_SECTION_OF[key]}] {key} {msg}")

        def setattr_(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        for key in ("width_px", "height_px"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int):
                raise fail(key, f"= {v!r}: must be an integer")
            if not -(2**63) <= v < 2**63:  # the core checks the range (> 0, < 2^32) of what converts
                raise fail(key, f"= {v!r}: must be > 0 and < 2^32")
        for key in ("pixel_pitch_um", "focal_length_mm", "focal_length_px", "aperture_diameter_mm", "transmission"):
            v = getattr(self, key)
            if v is not None:
                setattr_(key, _real(v, lambda msg, k=key: fail(k, msg)))
        band = self.passband_nm
        if band is not None:
            if isinstance(band, (str, bytes)) or not hasattr(band, "__len__") or len(band) != 2:
                raise fail("passband_nm", f"= {band!r}: must be a pair [lo, hi] of numbers, nm")
            setattr_("passband_nm", tuple(_real(c, lambda msg: fail("passband_nm", msg)) for c in band))
        for key in (*_DISTORTION_KEYS, "tilt_x_deg", "tilt_y_deg"):
            setattr_(key, _real(getattr(self, key), lambda msg, k=key: fail(k, msg)))
        # Range checks the core does not see (it works in pixels and radians).
        for key in ("pixel_pitch_um", "focal_length_mm", "aperture_diameter_mm"):
            v = getattr(self, key)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise fail(key, f"= {v!r}: must be finite and > 0")
        pp = self.principal_point_px
        if pp is not None:
            if isinstance(pp, (str, bytes)) or not hasattr(pp, "__len__") or len(pp) != 2:
                raise fail("principal_point_px", f"= {pp!r}: must be a pair [x, y] of numbers, pixels")
            setattr_(
                "principal_point_px",
                tuple(_real(c, lambda msg: fail("principal_point_px", msg)) for c in pp),
            )
        if not isinstance(self.extra, Mapping):
            raise InvalidParameterError(f"{where}: extra must be a mapping of other sections, got {self.extra!r}")
        for name in ("sensor", "optics"):
            if name in self.extra:
                raise InvalidParameterError(f"{where}: extra must not hold the [{name}] section")

        if (self.focal_length_mm is None) == (self.focal_length_px is None):
            raise InvalidParameterError(
                f"{where}: [optics] give exactly one of focal_length_mm and focal_length_px "
                f"(got {'both' if self.focal_length_mm is not None else 'neither'})"
            )
        if self.focal_length_mm is not None:
            if self.pixel_pitch_um is None:
                raise InvalidParameterError(
                    f"{where}: [sensor] pixel_pitch_um is required when [optics] focal_length_mm is given"
                )
            focal_length_px = self.focal_length_mm * 1e3 / self.pixel_pitch_um
            focal_key = "[optics] focal_length_mm"
        else:
            assert self.focal_length_px is not None
            focal_length_px = self.focal_length_px
            focal_key = "[optics] focal_length_px"
        try:
            cam = Camera(
                self.width_px,
                self.height_px,
                focal_length_px,
                principal_point_px=self.principal_point_px,
                k1=self.k1,
                k2=self.k2,
                k3=self.k3,
                p1=self.p1,
                p2=self.p2,
                tilt_x_rad=math.radians(self.tilt_x_deg),
                tilt_y_rad=math.radians(self.tilt_y_deg),
            )
        except InvalidParameterError as e:
            m = re.match(r"invalid (\S+) =", str(e))
            core_field = m.group(1) if m else ""
            key = focal_key if core_field == "focal_length_px" else _CORE_FIELD_TO_KEY.get(core_field, "")
            raise InvalidParameterError(f"{where}: {key + ': ' if key else ''}{e}") from e
        setattr_("camera", cam)

    @property
    def resolved_focal_length_px(self) -> float:
        """Focal length, pixels (given, or ``focal_length_mm * 1000 / pixel_pitch_um``)."""
        return self.camera.focal_length_px

    @property
    def resolved_focal_length_mm(self) -> float | None:
        """Focal length, millimetres (given, or from ``focal_length_px`` and the pitch; None without a pitch)."""
        if self.focal_length_mm is not None:
            return self.focal_length_mm
        if self.pixel_pitch_um is None:
            return None
        return self.camera.focal_length_px * (self.pixel_pitch_um * 1e-3)  # px * um first could overflow

    @property
    def fov_x_deg(self) -> float:
        """Full field of view across the width, degrees (see ``Camera.fov_x_deg``)."""
        return self.camera.fov_x_deg

    @property
    def fov_y_deg(self) -> float:
        """Full field of view across the height, degrees (see ``Camera.fov_y_deg``)."""
        return self.camera.fov_y_deg


def _real(v: Any, fail: Any) -> float:
    """``float(v)`` for an int or float (not bool), else the error ``fail(msg)``."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise fail(f"= {v!r}: must be a number")
    return float(v)


def as_camera(camera: Any) -> Camera | None:
    """``camera`` as the core's :class:`Camera`: a Camera itself, a :class:`CameraDescription`'s, or None;
    InvalidParameterError for anything else."""
    if camera is None or isinstance(camera, Camera):
        return camera
    cam = getattr(camera, "camera", None)  # a CameraDescription
    if isinstance(cam, Camera):
        return cam
    raise InvalidParameterError(f"camera must be a Camera or a CameraDescription, got {type(camera).__name__}")


def load_camera(path: str | PathLike[str]) -> CameraDescription:
    """Reads a camera description file (TOML; format in the module docstring and ``docs/camera.md``).

    Parameters
    ----------
    path : str or path-like
        The ``.toml`` file.

    Returns
    -------
    CameraDescription
        Its fields as given, other sections in ``extra``, and the validated ``camera``.

    Raises
    ------
    FileNotFoundError
        The file does not exist (the message names it).
    InvalidParameterError
        Invalid TOML, or a missing, unknown, mistyped or out-of-range key (the message names the file and key).
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            doc = tomllib.load(fh)
    except FileNotFoundError:
        raise FileNotFoundError(errno.ENOENT, "camera description file not found", str(p)) from None
    except tomllib.TOMLDecodeError as e:
        raise InvalidParameterError(f"{p}: not a valid TOML file: {e}") from e
    except UnicodeDecodeError as e:
        raise InvalidParameterError(f"{p}: not a valid TOML file (not UTF-8): {e}") from e
    except RecursionError:
        raise InvalidParameterError(f"{p}: not a camera file: its tables or arrays are nested too deeply") from None
    return description_from_dict(doc, source=str(p))


def description_from_dict(doc: Mapping[str, Any], source: str | None = None) -> CameraDescription:
    """Builds a :class:`CameraDescription` from a parsed TOML document (a dict as ``tomllib`` returns).

    ``source`` names the document in error messages. Raises :class:`InvalidParameterError` as
    :func:`load_camera` does.
    """
    where = source if source is not None else "camera description"
    kwargs: dict[str, Any] = {}
    for name, allowed in (("sensor", SENSOR_KEYS), ("optics", OPTICS_KEYS)):
        if name not in doc:
            raise InvalidParameterError(f"{where}: missing section [{name}]")
        table = doc[name]
        if not isinstance(table, Mapping):
            raise InvalidParameterError(f"{where}: [{name}] must be a table, got {table!r}")
        for key, value in table.items():
            if key not in allowed:
                raise InvalidParameterError(
                    f"{where}: unknown key [{name}] {key} (allowed keys: {', '.join(allowed)})"
                )
            kwargs[key] = value
    for key in ("width_px", "height_px"):
        if key not in kwargs:
            raise InvalidParameterError(f"{where}: missing key [sensor] {key}")
    extra = {k: v for k, v in doc.items() if k not in ("sensor", "optics")}
    return CameraDescription(**kwargs, extra=extra, source=source)


def default_camera() -> CameraDescription:
    """The built-in default camera, ``startrack/data/default_camera.toml``.

    1024 x 1024 pixels of 5.5 um, a 20 mm lens with a 14.3 mm aperture (f/1.4), no distortion or tilt:
    3636.36 px focal length, 16.03 deg square field of view.
    """
    with resources.as_file(resources.files("startrack") / "data" / "default_camera.toml") as path:
        return load_camera(path)


def camera_to_toml(desc: CameraDescription) -> str:
    """The TOML text of a description; :func:`load_camera` of it gives an equal description.

    Writes ``[sensor]``, ``[optics]`` (keys that were not given are left out, except the distortion and tilt,
    always written) and then everything in ``extra``.
    """
    lines = ["# startrack camera description (docs/camera.md); units are in the key names", ""]
    scalars = {k: v for k, v in desc.extra.items() if not _is_table(v) and not _is_table_array(v)}
    for key, value in scalars.items():
        lines.append(f"{_key(key)} = {_value(value)}")
    if scalars:
        lines.append("")
    sensor: dict[str, Any] = {"width_px": desc.width_px, "height_px": desc.height_px}
    if desc.pixel_pitch_um is not None:
        sensor["pixel_pitch_um"] = desc.pixel_pitch_um
    optics: dict[str, Any] = {}
    for key in ("focal_length_mm", "focal_length_px", "aperture_diameter_mm", "passband_nm", "transmission",
                "principal_point_px"):
        v = getattr(desc, key)
        if v is not None:
            optics[key] = list(v) if key in ("principal_point_px", "passband_nm") else v
    for key in (*_DISTORTION_KEYS, "tilt_x_deg", "tilt_y_deg"):
        optics[key] = getattr(desc, key)
    tables = {"sensor": sensor, "optics": optics}
    tables.update({k: v for k, v in desc.extra.items() if k not in scalars})
    for key, value in tables.items():
        _dump_table(lines, [key], value)
    return "\n".join(lines).rstrip("\n") + "\n"


def save_camera(desc: CameraDescription, path: str | PathLike[str]) -> None:
    """Writes :func:`camera_to_toml` of ``desc`` to ``path`` (UTF-8), replacing the file."""
    Path(path).write_text(camera_to_toml(desc), encoding="utf-8")


# ---- a minimal TOML writer (the standard library only reads TOML) -----------------------------------------------

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _is_table(v: Any) -> bool:
    return isinstance(v, Mapping)


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and len(v) > 0 and all(isinstance(x, Mapping) for x in v)


def _key(k: str) -> str:
    return k if _BARE_KEY.match(k) else json.dumps(k)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (datetime.datetime, datetime.date, datetime.time)):
        return v.isoformat()
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise InvalidParameterError(f"cannot write {v!r} ({type(v).__name__}) to TOML")


def _dump_table(lines: list[str], path: list[str], table: Any) -> None:
    header = ".".join(_key(p) for p in path)
    if _is_table_array(table):
        for item in table:
            lines.append(f"[[{header}]]")
            _dump_body(lines, path, item, in_array=True)
        return
    lines.append(f"[{header}]")
    _dump_body(lines, path, table, in_array=False)


def _dump_body(lines: list[str], path: list[str], table: Mapping[str, Any], in_array: bool) -> None:
    nested = {}
    for k, v in table.items():
        if (_is_table(v) and not in_array) or _is_table_array(v):
            nested[k] = v
        else:
            lines.append(f"{_key(k)} = {_value(v)}")
    lines.append("")
    for k, v in nested.items():
        _dump_table(lines, [*path, k], v)

