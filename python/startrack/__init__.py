"""startrack: an open-source autonomous star tracker.

The Rust core (``startrack._core``) does everything per pixel and per frame; this package adds what runs once or on
a desk: catalog compilation, camera description files, design calculators, studies, plots and the ``startrack``
command line.

Conventions (``docs/conventions.md``): radians and SI unless a name says otherwise (``fov_deg``); the attitude is the
rotation ``cam_from_icrs`` as a scalar-last quaternion ``(x, y, z, w)`` (so
``scipy.spatial.transform.Rotation.from_quat(q).apply(v_icrs)`` gives camera-frame vectors); pixels are
``(x, y)`` = (column, row) with the top-left pixel's centre at ``(0.5, 0.5)``.
"""

from startrack._core import (
    AttitudeSolution,
    Camera,
    Catalog,
    Detections,
    FieldStars,
    PatternIndex,
    Pointing,
    SensorParams,
    SimFrame,
    Simulator,
    SmearPaths,
    SolveResult,
    Solver,
    Tracker,
    TrackResult,
    __version__,
    centroid_windows,
    detect_stars,
    matrix_to_quaternion,
    pointing_from_quaternion,
    render_frame,
    smear_path_icrs,
    smear_path_px,
    quaternion_from_pointing,
    quaternion_to_matrix,
    quest,
    svd_attitude,
)
from startrack.camera import CameraDescription, camera_to_toml, default_camera, load_camera, save_camera
from startrack.catalog import DEFAULT_CATALOG_PATH, build_catalog, load_catalog, write_catalog
from startrack.sensor import SensorDescription, default_sensor, load_sensor
from startrack.ranges import default_solver, load_index
from startrack.solve import solve_centroids, solve_image
from startrack.simulate import FrameSimulator, FrameTruth, SimulatedFrame, simulate_frame
from startrack.errors import (
    AttitudeError,
    CatalogFileError,
    ImageFileError,
    InvalidParameterError,
    NotImagedError,
    ShapeError,
    SimulationError,
    StartrackError,
    UsageError,
)

__all__ = [
    "AttitudeError",
    "AttitudeSolution",
    "Camera",
    "CameraDescription",
    "Catalog",
    "CatalogFileError",
    "DEFAULT_CATALOG_PATH",
    "Detections",
    "FieldStars",
    "FrameSimulator",
    "FrameTruth",
    "ImageFileError",
    "InvalidParameterError",
    "NotImagedError",
    "PatternIndex",
    "Pointing",
    "SensorDescription",
    "SensorParams",
    "ShapeError",
    "SimFrame",
    "SimulatedFrame",
    "SimulationError",
    "Simulator",
    "SmearPaths",
    "SolveResult",
    "Solver",
    "StartrackError",
    "TrackResult",
    "Tracker",
    "UsageError",
    "__version__",
    "build_catalog",
    "camera_to_toml",
    "centroid_windows",
    "default_camera",
    "default_sensor",
    "default_solver",
    "detect_stars",
    "load_camera",
    "load_catalog",
    "load_index",
    "load_sensor",
    "matrix_to_quaternion",
    "pointing_from_quaternion",
    "quaternion_from_pointing",
    "quaternion_to_matrix",
    "quest",
    "render_frame",
    "save_camera",
    "simulate_frame",
    "smear_path_icrs",
    "smear_path_px",
    "solve_centroids",
    "solve_image",
    "svd_attitude",
    "write_catalog",
]
