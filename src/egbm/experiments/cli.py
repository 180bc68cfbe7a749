"""``egbm simulate``, ``egbm ucs-model`` and ``egbm calibrate``.

Config and flags speak mm/MPa/kN; this is the edge where they become SI.
"""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path

logger = logging.getLogger(__name__)


def register(subparsers) -> None:
    _register_simulate(subparsers)
    _register_ucs_model(subparsers)
    _register_calibrate(subparsers)


# ---------------------------------------------------------------------------------- simulate
def _register_simulate(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate", help="run a DEM experiment (scb, ucs) on a model file",
        description="Run a DEM experiment on a model file and write docs/run-format.md.")
    p.add_argument("model", help="model file (.npz, docs/model-format.md)")
    p.add_argument("--experiment", required=True, choices=("scb", "ucs"))
    p.add_argument("--out", required=True, help="run directory (docs/run-format.md)")
    add_run_arguments(p)
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="on an error, also print the full traceback (as `egbm --debug`)")
    p.add_argument("--snapshot-every", type=int, default=0, metavar="N",
                   help="keep the particle and contact state every N records in snapshots.npz "
                        "(for `egbm export-vtk`; 0, the default: none)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar even on a terminal (periodic log lines instead)")
    p.set_defaults(func=simulate_main)


def add_run_arguments(p) -> None:
    """The loading and DEM flags of one run; ``egbm simulate`` and ``egbm calibrate`` share
    them, so the workflow passes both the same flags and a calibration trial is run exactly
    like a study run."""
    p.add_argument("--rate-m-s", type=float, default=0.05,
                   help="loading velocity [m/s] (SCB roller; UCS: platen closing speed)")
    p.add_argument("--fast-rate-m-s", type=float, default=None,
                   help="velocity of a fast elastic phase [m/s] (default: none)")
    p.add_argument("--switch-at", choices=("crack", "load"), default="crack",
                   help="end the fast phase at the first break or at a load fraction")
    p.add_argument("--switch-fraction", type=float, default=0.6,
                   help="--switch-at load: fraction of --peak-estimate-kn")
    p.add_argument("--peak-estimate-kn", type=float, default=None,
                   help="estimated peak load [kN] for --switch-at load")
    p.add_argument("--ramp-transits", type=float, default=0.0,
                   help="velocity ramps (start, fast-to-slow) in wave transit times (0: steps)")
    p.add_argument("--cap-half-width-mm", type=float, default=0.0,
                   help="SCB: rigid loading cap of this half width under the roller [mm] "
                        "(0: bare roller)")
    p.add_argument("--static-start-fraction", type=float, default=None,
                   help="SCB: solve the elastic phase statically and start the explicit run at "
                        "this fraction of the predicted first-break load (default: explicit "
                        "from zero)")
    p.add_argument("--damping", type=float, default=0.7, help="local damping alpha")
    p.add_argument("--damping-memory-transits", type=float, default=0.0,
                   help="relative local damping: memory of the running-mean velocity in wave "
                        "transit times (0: classic local damping)")
    p.add_argument("--mass-scaling-quantile", type=float, default=None,
                   help="per-particle density scaling: lift every particle's stable step to "
                        "this quantile of all (default: off)")
    p.add_argument("--dt-safety", type=float, default=0.4, help="time-step safety factor")
    p.add_argument("--density-scale", type=float, default=1.0, help="uniform mass scaling")
    p.add_argument("--stop-fraction", type=float, default=0.7,
                   help="stop when load < this fraction of the peak, after the peak")
    p.add_argument("--min-cracks", type=int, default=1,
                   help="breaks needed before the post-peak stop may fire")
    p.add_argument("--post-peak-rate-factor", type=float, default=1.0,
                   help="SCB: after the peak (load below --post-peak-switch-fraction x P_max) "
                        "the roller speeds up to this multiple of the rate (1: one rate)")
    p.add_argument("--post-peak-switch-fraction", type=float, default=0.8,
                   help="SCB: load fraction of P_max below which the post-peak rate applies")
    p.add_argument("--max-disp-mm", type=float, default=0.5, help="hard stop on travel [mm]")
    p.add_argument("--max-steps", type=int, default=10_000_000)
    p.add_argument("--record-every", type=int, default=200, help="history interval [steps]")
    p.add_argument("--checkpoint-every", type=int, default=20_000, help="[steps]")
    p.add_argument("--checkpoint-dir", default=None,
                   help="checkpoint folder (default: OUT.checkpoint, outside the outputs)")
    p.add_argument("--roller-radius-mm", type=float, default=2.5, help="SCB rollers [mm]")
    p.add_argument("--boundary-modulus-gpa", type=float, default=64.0,
                   help="E* of the roller (SCB) and platen (UCS) contacts [GPa]: "
                        "k_n = 2 t E*, k_s = k_n")
    p.add_argument("--quasi-static-tolerance", type=float, default=0.02,
                   help="accepted |P - sum of supports| / P at the peak")
    p.add_argument("--no-circles", action="store_true", help="skip measurement circles")
    p.add_argument("--circle-diameter-mm", type=float, default=1.25,
                   help="SCB measurement-circle diameter [mm] (Figure 16)")
    p.add_argument("--circle-columns-mm", type=float, nargs="+", default=[-1.25, 0.0, 1.25],
                   help="SCB: x [mm] of the circle columns from the notch tip to the top")
    p.add_argument("--no-support-columns", action="store_true",
                   help="SCB: no circle columns above the supports")


def experiment_from_args(args):
    """The experiment object the ``simulate`` flags describe (SI settings)."""
    from egbm.experiments import get_experiment

    common = dict(rate=args.rate_m_s, fast_rate=args.fast_rate_m_s, switch_at=args.switch_at,
                  switch_fraction=args.switch_fraction,
                  peak_estimate=None if args.peak_estimate_kn is None
                  else args.peak_estimate_kn * 1e3,
                  ramp_transits=args.ramp_transits, stop_fraction=args.stop_fraction,
                  min_cracks=args.min_cracks, max_disp=args.max_disp_mm * 1e-3)
    if args.experiment == "scb":
        return get_experiment("scb", roller_radius=args.roller_radius_mm * 1e-3,
                              cap_half_width=args.cap_half_width_mm * 1e-3,
                              circle_diameter=args.circle_diameter_mm * 1e-3,
                              circle_columns=tuple(x * 1e-3 for x in args.circle_columns_mm),
                              support_columns=not args.no_support_columns,
                              roller_emod=args.boundary_modulus_gpa * 1e9,
                              post_peak_rate_factor=args.post_peak_rate_factor,
                              post_peak_switch_fraction=args.post_peak_switch_fraction,
                              **common)
    return get_experiment(args.experiment, platen_emod=args.boundary_modulus_gpa * 1e9, **common)


def run_kwargs_from_args(args) -> dict:
    """``run_simulation`` keyword arguments of the run flags (numerics and records; not the
    experiment, the circles or the checkpoints)."""
    return dict(dt_safety=args.dt_safety, damping=args.damping, density_scale=args.density_scale,
                damping_memory_transits=args.damping_memory_transits,
                mass_scaling_quantile=args.mass_scaling_quantile, max_steps=args.max_steps,
                record_every=args.record_every,
                quasi_static_tolerance=args.quasi_static_tolerance,
                static_start_fraction=args.static_start_fraction or None)


def simulate_main(args: argparse.Namespace) -> int:
    from egbm.dem.driver import run_simulation
    from egbm.dem.engine import SimulationError
    from egbm.dem.model_file import load_model
    from egbm.dem.observers import ProgressBar, SnapshotRecorder, wants_progress_bar
    from egbm.diagnostics import UserError

    model = load_model(args.model)
    experiment = experiment_from_args(args)
    observers = []
    if args.snapshot_every < 0:
        raise ValueError(f"--snapshot-every {args.snapshot_every}; expected 0 (off) or a "
                         "whole number of records")
    if args.snapshot_every:
        observers.append(SnapshotRecorder(args.snapshot_every))
    bar = not args.no_progress and wants_progress_bar()
    if bar:
        observers.append(ProgressBar(args.max_steps, label=Path(args.out).name))
    ck = args.checkpoint_dir or str(Path(args.out).with_name(Path(args.out).name + ".checkpoint"))
    try:
        result = run_simulation(model, experiment, **run_kwargs_from_args(args),
                                circles=not args.no_circles, checkpoint_dir=ck,
                                checkpoint_every=args.checkpoint_every, out_dir=args.out,
                                observers=observers,
                                progress_every_s=math.inf if bar else 10.0)
    except SimulationError as exc:
        # a blow-up mid-run: one line naming the model, the step and the particles (the
        # traceback only with --debug); no run files are written, a checkpoint stays
        raise UserError(f"{args.model}: the {args.experiment} run of {model.n_particles} particles "
                        f"failed at {exc}") from exc
    s = result.summary
    qs = s.get("quasi_static") or {}
    logger.info("%s: peak %.4g N at %.4g mm, %d steps, %.1f s, stop %s, quasi-static diff %s, "
                "%.3g particle-steps/s", args.out, s["peak_load_N"] or 0.0,
                (s["disp_at_peak_m"] or 0.0) * 1e3, s["steps"], s["wall_s"], s["stop_reason"],
                f"{qs['rel_diff']:.3%}" if qs else "n/a", s["particle_steps_per_s"])
    return 0


# ---------------------------------------------------------------------------------- ucs-model
def _register_ucs_model(subparsers) -> None:
    p = subparsers.add_parser(
        "ucs-model", help="build a rectangular UCS specimen model (paper Figure 11)",
        description="Rectangular packing (100 x 50 mm by default) with Voronoi grains of a "
                    "composition and the configured microparameters.")
    p.add_argument("--config", required=True, help="config YAML (microparameters, particles, "
                                                   "seeds, ucs.*)")
    p.add_argument("--out", required=True, help="model NPZ to write")
    p.add_argument("--report", default=None, help="also write the build meta as JSON")
    p.add_argument("--r-min-mm", type=float, default=None,
                   help="minimum radius [mm] (default ucs.r_min_mm, else particles.r_min_mm)")
    p.add_argument("--width-mm", type=float, default=None, help="default ucs.width_mm or 50")
    p.add_argument("--height-mm", type=float, default=None, help="default ucs.height_mm or 100")
    p.add_argument("--seed", type=int, default=None, help="default config seeds.packing")
    p.set_defaults(func=_ucs_model_main)


def _ucs_model_main(args) -> int:
    from egbm.config import load_config
    from egbm.specimen.ucs import build_ucs_model_from_config

    cfg = load_config(args.config)
    meta = build_ucs_model_from_config(
        cfg, out=args.out, report=args.report,
        r_min=None if args.r_min_mm is None else args.r_min_mm * 1e-3,
        width=None if args.width_mm is None else args.width_mm * 1e-3,
        height=None if args.height_mm is None else args.height_mm * 1e-3, seed=args.seed,
        where=args.config)
    c = meta["counts"]
    print(f"{args.out}: {c['n_particles']} particles, {c['n_parallel_bonds']} parallel bonds, "
          f"{c['n_smooth_joints']} smooth joints, {c['n_grains']} grains")
    return 0


# ---------------------------------------------------------------------------------- calibrate
def _register_calibrate(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate", help="calibration search (paper section 5.1): strength and modulus factors",
        description="Search a common factor on all bond strengths (and one on moduli) so that "
                    "the calibration specimen's SCB K_IC (and UCS E, UCS where configured) "
                    "match the targets; writes parameters.yaml, calibration.csv/.md, "
                    "search.json.")
    p.add_argument("--config", required=True, help="config YAML (calibration.*, loading.*, "
                                                   "dem.*, scb.*, microparameters)")
    p.add_argument("--model", required=True, help="the calibration specimen's SCB model NPZ")
    p.add_argument("--ucs-model", default=None, help="UCS model NPZ (for E/UCS targets)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--max-runs", type=int, default=None, help="SCB runs at most (default "
                                                              "calibration.max_runs or 6)")
    p.add_argument("--specimen", default=None, help="specimen id recorded in calibration.json")
    add_run_arguments(p)
    p.set_defaults(func=_calibrate_main, experiment="scb")


def _calibrate_main(args) -> int:
    from egbm.config import load_config
    from egbm.experiments.calibration import calibrate_from_config

    cfg = load_config(args.config)
    # the SCB trials are built from the same flags as `egbm simulate --experiment scb`
    out = calibrate_from_config(cfg, model=args.model, ucs_model=args.ucs_model, out=args.out,
                                experiment=experiment_from_args(args),
                                run_kwargs=run_kwargs_from_args(args), specimen=args.specimen,
                                max_runs=args.max_runs, where=args.config)
    print(f"{args.out}: strength factor {out['strength_factor']:.4f}, modulus factor "
          f"{out['modulus_factor']:.4f}, K_IC {out['k_ic_Pa_sqrt_m'] / 1e6:.4f} MPa m^0.5 "
          f"after {out['scb_runs']} SCB runs")
    return 0
