"""File formats startrack reads and writes on the desk side: camera images (:mod:`startrack.io.images`) and
simulated frames with their truth sidecar (:mod:`startrack.io.frame_files`)."""

from startrack.io.images import GREY_WEIGHTS, LoadedImage, load_image, read_image, read_npy_frame, to_grey

__all__ = ["GREY_WEIGHTS", "LoadedImage", "load_image", "read_image", "read_npy_frame", "to_grey"]
