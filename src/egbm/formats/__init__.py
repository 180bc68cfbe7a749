"""The project's file formats at the lowest level: numpy-only readers that every stage uses,
so that no stage imports another to read its files (docs/model-format.md, docs/run-format.md).

- :mod:`egbm.formats.model` - the ``egbm-model`` NPZ: format tag and version checks, arrays;
- :mod:`egbm.formats.run` - run directories: history, cracks, circles, summary.

The DEM stage validates model arrays against its contact laws on top (their keys belong to the
law registry) and writes both formats; everything else reads them here.
"""

from egbm.formats.model import (
    MODEL_FORMAT,
    MODEL_FORMAT_VERSION,
    particle_count,
    read_model_npz,
)

__all__ = ["MODEL_FORMAT", "MODEL_FORMAT_VERSION", "particle_count", "read_model_npz"]
