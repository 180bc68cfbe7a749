"""Image processing (paper section 2): photograph -> mineral map -> watertight grain fabric.

Public API
----------
srgb_to_lab, read_photo, Thresholds, classify, median_classify, auto_thresholds,
remove_specks, grey_image, label_grains, grain_table, composition, size_statistics,
pixel_polygons, simplify_coverage, check_coverage, boundary_segments, process_photo,
segment_photo, write_outputs, model_to_photo, check_window, read_polygon_shapefile.
"""

from egbm.lazy import lazy_exports

#: module -> its public names, imported on first use: `egbm build egbm` needs only
#: model_to_photo, not the segmentation's cv2, skimage, shapely and scipy.stats (about 0.5 s)
_EXPORTS = {
    "egbm.imaging.colour": ("srgb_to_lab",),
    "egbm.imaging.enhance": ("GREY_LEVELS", "grey_image", "remove_specks"),
    "egbm.imaging.grains": ("composition", "grain_table", "label_grains", "size_statistics"),
    "egbm.imaging.photo": ("read_photo",),
    "egbm.imaging.pipeline": ("SegmentationResult", "process_photo", "segment_photo",
                              "write_outputs"),
    "egbm.imaging.segment": ("Thresholds", "auto_thresholds", "classify", "median_classify"),
    "egbm.imaging.vectorise": ("boundary_segments", "check_coverage", "pixel_polygons",
                               "simplify_coverage"),
    "egbm.imaging.window": ("check_window", "model_to_photo", "window_extent"),
}

__all__ = sorted(name for names in _EXPORTS.values() for name in names)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
