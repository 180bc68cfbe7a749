"""Image processing (paper section 2): photograph -> mineral map -> watertight grain fabric.

Public API
----------
srgb_to_lab, read_photo, Thresholds, classify, median_classify, auto_thresholds,
remove_specks, grey_image, label_grains, grain_table, composition, size_statistics,
pixel_polygons, simplify_coverage, check_coverage, boundary_segments, process_photo,
segment_photo, write_outputs, model_to_photo, check_window, read_polygon_shapefile.
"""

from egbm.imaging.colour import srgb_to_lab
from egbm.imaging.enhance import GREY_LEVELS, grey_image, remove_specks
from egbm.imaging.grains import composition, grain_table, label_grains, size_statistics
from egbm.imaging.photo import read_photo
from egbm.imaging.pipeline import SegmentationResult, process_photo, segment_photo, write_outputs
from egbm.imaging.segment import Thresholds, auto_thresholds, classify, median_classify
from egbm.imaging.vectorise import (
    boundary_segments,
    check_coverage,
    pixel_polygons,
    simplify_coverage,
)
from egbm.imaging.window import check_window, model_to_photo, window_extent

__all__ = [
    "GREY_LEVELS", "SegmentationResult", "Thresholds", "auto_thresholds", "boundary_segments",
    "check_coverage", "check_window", "classify", "composition", "grain_table", "grey_image",
    "label_grains", "median_classify", "model_to_photo", "pixel_polygons", "process_photo",
    "read_photo", "remove_specks", "segment_photo", "simplify_coverage", "size_statistics",
    "srgb_to_lab", "window_extent", "write_outputs",
]
