"""``egbm fidelity``: the speed-against-error study of docs/fidelity.md.

Subcommands (units as in the config: mm, m/s):

- ``egbm fidelity run --model M --knob rate --value 0.05 --out DIR`` runs one setting (the base
  with one knob changed) and writes DIR (docs/run-format.md) plus ``analysis.json``;
- ``egbm fidelity table --runs DIR... --out fidelity.csv --figure pareto.png`` compares every
  run with its knob's reference and writes the table and the Pareto figure;
- ``egbm fidelity grid`` prints the run ids of the default grid (one line: knob value run_id).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from egbm.experiments.fidelity import (
    BASE,
    DEFAULT_KNOBS,
    FIXED,
    KNOB_UNITS,
    base_from_config,
    expand_grid,
    fixed_from_config,
    pareto_figure,
    run_setting,
    same_settings,
    table_rows,
)
from egbm.io import write_csv


def _si(knob: str, value: float) -> float:
    return float(value) / KNOB_UNITS[knob][1]


def _base_from(items: list[str] | None, config: str | None = None) -> dict:
    """The base setting: the config's default profile (``--config``) or :data:`BASE`, then the
    ``--base KEY=VALUE`` overrides."""
    if config:
        from egbm.config import load_config

        base = base_from_config(load_config(config))
    else:
        base = dict(BASE)
    for item in items or []:
        key, sep, text = item.partition("=")
        if not sep or key not in BASE:
            raise ValueError(f"--base {item!r}: expected KEY=VALUE with KEY one of {sorted(BASE)}")
        try:
            base[key] = _si(key, float(text))
        except ValueError:
            raise ValueError(f"--base {item!r}: {text!r} is not a number") from None
    return base


def _fixed_from(args) -> dict:
    """The fixed protocol: the config's (``--config``) or :data:`FIXED`, then the flags given."""
    if args.config:
        from egbm.config import load_config

        fixed = fixed_from_config(load_config(args.config))
    else:
        fixed = dict(FIXED)
    given = {"ramp_transits": args.ramp_transits, "min_cracks": args.min_cracks,
             "max_disp": None if args.max_disp_mm is None else args.max_disp_mm * 1e-3,
             "roller_radius": None if args.roller_radius_mm is None
             else args.roller_radius_mm * 1e-3,
             "record_every": args.record_every}
    fixed.update({k: v for k, v in given.items() if v is not None})
    return fixed


def run_settings_from_args(args) -> dict:
    """The settings (SI) of an ``egbm fidelity run`` call: the base (``--config``, then every
    ``--base KEY=VALUE``) with ``--knob`` set to ``--value``."""
    if args.knob not in BASE:
        raise ValueError(f"--knob {args.knob!r}: expected one of {sorted(BASE)}")
    return {**_base_from(args.base, args.config), args.knob: _si(args.knob, args.value)}


def _cmd_run(args) -> int:
    settings = run_settings_from_args(args)
    if not Path(args.model).exists():
        raise ValueError(f"--model {args.model}: no such file")
    import numba

    numba.set_num_threads(1)
    res = run_setting(model=args.model, settings=settings, run_dir=args.out,
                      fixed=_fixed_from(args))
    print(json.dumps({"run_dir": args.out, "wall_s": res["wall_s"], "steps": res["steps"],
                      "peak_load_N": res.get("peak_load_N")}))
    return 0


def _cmd_table(args) -> int:
    """Group the run directories by specimen; each must hold fidelity_settings.json."""
    base = _base_from(args.base, args.config)
    grid = expand_grid(base, DEFAULT_KNOBS)
    expected = {row["run_id"]: row["settings"] for row in grid}
    by_spec: dict[str, dict[str, dict]] = {}
    for run_dir in args.runs:
        run_dir = Path(run_dir).parent if Path(run_dir).is_file() else Path(run_dir)
        marker = run_dir / "fidelity_settings.json"
        if not marker.exists():
            raise ValueError(f"{run_dir}: no fidelity_settings.json (not an `egbm fidelity run`)")
        record = json.loads(marker.read_text())
        _check_settings(run_dir, record["settings"], expected.get(run_dir.name))
        res = run_setting(model=record["model"], settings=record["settings"], run_dir=run_dir,
                          fixed=record["fixed"])
        by_spec.setdefault(res.get("specimen") or run_dir.parent.name, {})[run_dir.name] = res
    rows = []
    for specimen, results in by_spec.items():
        for knob in DEFAULT_KNOBS:
            kgrid = [r for r in grid if r["knob"] == knob.name]
            if all(r["run_id"] in results for r in kgrid):
                rows += table_rows(kgrid, results, specimen)
    if not rows:
        raise ValueError("egbm fidelity table: no knob has all its runs (reference included)")
    import pandas as pd

    frame = pd.DataFrame(rows)
    if args.figure:
        pareto_figure(frame, args.figure)
    write_csv(args.out, frame)
    return 0


def _check_settings(run_dir: Path, ran: dict, expected: dict | None) -> None:
    """A run whose recorded settings are not those its run id names is refused (a reference
    run without its overrides would otherwise be compared as if it had them)."""
    if expected is None or same_settings(ran, expected):
        return
    wrong = {k: (ran.get(k), v) for k, v in expected.items()
             if not same_settings({k: ran.get(k, math.nan)}, {k: v})}
    raise ValueError(f"{run_dir}: the run's settings differ from those of its run id "
                     f"(setting: (ran, expected)) {wrong}; rerun it with the arguments of "
                     "egbm.experiments.fidelity.run_arguments")


def _cmd_grid(args) -> int:
    for row in expand_grid(_base_from(args.base, args.config), DEFAULT_KNOBS):
        unit, factor = KNOB_UNITS[row["knob"]]
        print(row["knob"], f"{row['value'] * factor:g}", row["run_id"])
    return 0


def _add_base(p) -> None:
    p.add_argument("--config", help="take the base setting from this config (dem.*, loading.*, "
                                    "fidelity.base_r_min_mm); default: the module's BASE")
    p.add_argument("--base", action="append", metavar="KEY=VALUE",
                   help="base setting (r_min and cap_half_width in mm, rate in m/s); repeatable")


def register(subparsers) -> None:
    parser = subparsers.add_parser("fidelity", help="speed-against-error study (docs/fidelity.md)",
                                   description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="fidelity_command", metavar="WHAT", required=True)

    p = sub.add_parser("run", help="run and analyse one setting (base with one knob changed)")
    p.add_argument("--model", required=True, help="model NPZ (at the setting's r_min)")
    p.add_argument("--knob", required=True, help=f"one of {', '.join(BASE)}")
    p.add_argument("--value", required=True, type=float,
                   help="knob value (r_min, cap_half_width in mm; rate, fast_rate in m/s; "
                        "damping_memory in wave transits; static_start as a fraction of P1, 0: off)")
    p.add_argument("--out", required=True, help="run directory")
    p.add_argument("--ramp-transits", type=float, default=None,
                   help=f"default: the config's, else {FIXED['ramp_transits']:g}")
    p.add_argument("--min-cracks", type=int, default=None,
                   help=f"default: the config's, else {FIXED['min_cracks']}")
    p.add_argument("--max-disp-mm", type=float, default=None,
                   help=f"default: the config's, else {FIXED['max_disp'] * 1e3:g}")
    p.add_argument("--roller-radius-mm", type=float, default=None,
                   help=f"default: the config's, else {FIXED['roller_radius'] * 1e3:g}")
    p.add_argument("--record-every", type=int, default=None,
                   help=f"history interval [steps] (default {FIXED['record_every']})")
    _add_base(p)
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("table", help="errors against the references, table and Pareto figure")
    p.add_argument("--runs", nargs="+", required=True, help="run directories of `fidelity run`")
    p.add_argument("--out", required=True, help="CSV to write")
    p.add_argument("--figure", help="Pareto figure (PNG) to write")
    _add_base(p)
    p.set_defaults(func=_cmd_table)

    p = sub.add_parser("grid", help="print the default grid: knob, value, run id")
    _add_base(p)
    p.set_defaults(func=_cmd_grid)
