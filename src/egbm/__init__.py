"""egbm: an extended grain-based model of rock deformation, end to end in Python.

Stages (one subpackage each, data flowing forward through files in ``results/``):
``synth`` (stand-in inputs), ``thinsection``, ``imaging``, ``specimen``, ``dem``,
``experiments``, ``analysis``, ``plots``.
"""

__version__ = "0.1.0"
