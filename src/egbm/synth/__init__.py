"""Stand-in study inputs with ground truth: granite photographs and thin-section microcracks.

The paper's photographs and traced microcracks are not public, so the workflow generates
deterministic stand-ins (same seed, same bytes) in the formats a user's real data would come in.
"""

from egbm.synth.microstructure import (
    DEFAULT_GRAIN_SHAPES,
    GrainShape,
    Microstructure,
    composition_of,
    make_microstructure,
)
from egbm.synth.photo import (
    DEFAULT_COMPOSITIONS,
    TABLE1_THRESHOLDS,
    PhotoStyle,
    SynthPhoto,
    generate_photo,
    load_truth,
    make_photo,
    truth_paths,
    write_photo,
)

__all__ = [
    "DEFAULT_COMPOSITIONS", "DEFAULT_GRAIN_SHAPES", "TABLE1_THRESHOLDS", "GrainShape",
    "Microstructure", "PhotoStyle", "SynthPhoto", "composition_of", "generate_photo",
    "load_truth", "make_microstructure", "make_photo", "truth_paths", "write_photo",
]
