"""``egbm export-vtk``: a run with snapshots as a ParaView time series (:mod:`egbm.dem.vtk`).

``egbm simulate`` itself lives in :mod:`egbm.experiments.cli` (experiment definitions belong to
egbm.experiments).
"""

from __future__ import annotations

import logging

logger = logging.getLogger(__name__)


def _cmd_export_vtk(args) -> int:
    from egbm.dem.vtk import export_vtk

    pvd = export_vtk(args.run_dir, args.model, args.out)
    logger.info("wrote %s", pvd)
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "export-vtk", help="write a run's snapshots as .vtu files and a .pvd for ParaView",
        description=__doc__.splitlines()[0])
    p.add_argument("run_dir", help="run directory with snapshots.npz (egbm simulate "
                   "--snapshot-every N)")
    p.add_argument("--model", required=True, help="the model file the run used")
    p.add_argument("--out", default=None, help="output folder (default RUN_DIR/vtk)")
    p.set_defaults(func=_cmd_export_vtk)
