"""Loading-protocol study: P_max, the quasi-static difference and wall time per SCB setting.

``python -m egbm.experiments.protocol_study MODEL OUT.csv [--case NAME key=value ...]`` runs one
SCB test per case (settings as in :class:`egbm.experiments.scb.SCBExperiment`, SI, plus the run
knobs ``dt_safety``, ``damping``, ``density_scale``, ``record_every``) and appends a row to
OUT.csv. Used for docs/decisions/experiments.md; one run at a time.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import pandas as pd

RUN_KEYS = ("dt_safety", "damping", "density_scale", "record_every", "max_steps")


def run_case(model, settings: dict, run_dir=None) -> dict:
    """Run one SCB case; returns its row (P_max [N], quasi-static rel. difference, wall [s]).
    With ``run_dir`` the run files (docs/run-format.md) are written there."""
    from egbm.dem.driver import run_simulation
    from egbm.experiments import get_experiment

    exp_settings = {k: v for k, v in settings.items() if k not in RUN_KEYS}
    run_settings = {k: v for k, v in settings.items() if k in RUN_KEYS}
    exp = get_experiment("scb", **exp_settings)
    t0 = time.perf_counter()
    res = run_simulation(model, exp, circles=False, out_dir=run_dir, **run_settings)
    wall = time.perf_counter() - t0
    s = res.summary
    qs = s["quasi_static"]
    hist = res.history
    first = hist.index[hist["broken"] >= 1]
    return {"particles": s["particles"], "steps": s["steps"], "wall_s": wall,
            "peak_load_N": s["peak_load_N"], "disp_at_peak_m": s["disp_at_peak_m"],
            "qs_rel_diff": qs["rel_diff"], "stop_reason": s["stop_reason"],
            "broken": s["broken"], "dt_s": s["dt_s"],
            "t_peak_over_transit": s["protocol"]["time_to_peak_over_transit"],
            "wave_transit_s": s["protocol"]["wave_transit_s"],
            "load_at_first_break_N": float(hist["load_N"].iloc[first[0]]) if len(first) else
            float("nan"),
            "settings": json.dumps(settings, sort_keys=True)}


def _value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"None": None, "true": True, "false": False}.get(text, text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model")
    ap.add_argument("out")
    ap.add_argument("--case", default="case")
    ap.add_argument("--run-dir", default=None, help="also write the run files here")
    ap.add_argument("settings", nargs="*", help="key=value (SI)")
    args = ap.parse_intermixed_args(argv)
    from egbm.dem.model_file import load_model

    model = load_model(args.model)
    settings = {k: _value(v) for k, v in (item.split("=", 1) for item in args.settings)}
    row = {"case": args.case, "model": Path(args.model).name,
           "load_avg_1min": os.getloadavg()[0], **run_case(model, settings, args.run_dir)}
    out = Path(args.out)
    frame = pd.DataFrame([row])
    frame.to_csv(out, mode="a", header=not out.exists(), index=False)
    print(pd.DataFrame([row]).drop(columns=["settings"]).to_string(index=False))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
