"""``egbm simulate MODEL --experiment NAME --out DIR``: run a DEM experiment on a model file.

Config speaks mm/MPa; this is the edge where they become SI.
"""

from __future__ import annotations

import argparse
import logging

EXPERIMENTS = ("scb",)


def register(subparsers) -> None:
    p = subparsers.add_parser("simulate", help="run a DEM experiment on a model file",
                              description=__doc__.splitlines()[0])
    p.add_argument("model", help="model file (.npz, docs/model-format.md)")
    p.add_argument("--experiment", required=True,
                   help=f"experiment name: {', '.join(EXPERIMENTS)} (or one that "
                        "egbm.experiments registers)")
    p.add_argument("--out", required=True, help="run directory (docs/run-format.md)")
    p.add_argument("--rate-m-s", type=float, default=0.05, help="loading velocity [m/s]")
    p.add_argument("--damping", type=float, default=0.7, help="local damping alpha")
    p.add_argument("--dt-safety", type=float, default=0.4, help="time-step safety factor")
    p.add_argument("--density-scale", type=float, default=1.0, help="uniform mass scaling")
    p.add_argument("--stop-fraction", type=float, default=0.7,
                   help="stop when load < this fraction of the peak, after the peak")
    p.add_argument("--max-disp-mm", type=float, default=0.5, help="hard stop on travel [mm]")
    p.add_argument("--max-steps", type=int, default=10_000_000)
    p.add_argument("--record-every", type=int, default=200, help="history interval [steps]")
    p.add_argument("--checkpoint-every", type=int, default=20_000, help="[steps]")
    p.add_argument("--checkpoint-dir", default=None,
                   help="checkpoint folder (default: OUT.checkpoint, outside the outputs)")
    p.add_argument("--roller-radius-mm", type=float, default=2.5)
    p.add_argument("--no-circles", action="store_true", help="skip measurement circles")
    p.set_defaults(func=main)


def _experiment(args):
    if args.experiment == "scb":
        from egbm.dem.driver import SCBExperiment

        return SCBExperiment(rate=args.rate_m_s, stop_fraction=args.stop_fraction,
                             max_disp=args.max_disp_mm * 1e-3,
                             roller_radius=args.roller_radius_mm * 1e-3)
    try:
        from egbm.experiments import get_experiment  # provided by the experiments stage
    except ImportError:
        get_experiment = None
    if get_experiment is None:
        raise ValueError(f"--experiment: unknown experiment {args.experiment!r}; expected one "
                         f"of {list(EXPERIMENTS)}")
    return get_experiment(args.experiment, args)


def main(args: argparse.Namespace) -> int:
    from pathlib import Path

    from egbm.dem.driver import run_simulation
    from egbm.dem.model_file import load_model

    model = load_model(args.model)
    experiment = _experiment(args)
    ck = args.checkpoint_dir or str(Path(args.out).with_name(Path(args.out).name + ".checkpoint"))
    result = run_simulation(model, experiment, dt_safety=args.dt_safety, damping=args.damping,
                            density_scale=args.density_scale, max_steps=args.max_steps,
                            record_every=args.record_every, circles=not args.no_circles,
                            checkpoint_dir=ck, checkpoint_every=args.checkpoint_every,
                            out_dir=args.out)
    s = result.summary
    logging.getLogger(__name__).info(
        "%s: peak %.4g N at %.4g mm, %d steps, stop %s, %.3g particle-steps/s",
        args.out, s["peak_load_N"] or 0.0, (s["disp_at_peak_m"] or 0.0) * 1e3, s["steps"],
        s["stop_reason"], s["particle_steps_per_s"])
    return 0
