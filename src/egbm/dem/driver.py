"""A generic run driver (records, stop rule, checkpoints, outputs) and the SCB experiment.

An *experiment* is any object with

- ``name`` (str) and ``settings`` (dict, JSON-serialisable, SI units),
- ``boundaries(model) -> list[Boundary]``: walls/rollers with their prescribed velocities,
- ``measure(sim, reactions) -> dict``: ``disp_m``, ``load_N`` (and, for SCB,
  ``support_left_N``, ``support_right_N``) from the last step's boundary reactions (B, 2),
- ``stop(history) -> str | None``: a stop reason given the rows recorded so far,
- ``circles(model) -> list[dict]``: measurement circles ``{id, column, x_m, y_m, radius_m}``.

:func:`run_simulation` drives any such object and writes docs/run-format.md.
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from egbm.dem import kernels as K
from egbm.dem.engine import Roller, Simulation
from egbm.dem.model_file import Model
from egbm.io import atomic_path, provenance, write_csv, write_json

logger = logging.getLogger(__name__)

HISTORY_COLUMNS = ["step", "time_s", "disp_m", "load_N", "support_left_N", "support_right_N",
                   "broken", "kinetic_J", "strain_J", "friction_J", "damping_J",
                   "boundary_work_J", "bond_break_J"]
CRACK_COLUMNS = ["step", "time_s", "x_m", "y_m", "nx", "ny", "size_m", "kind", "mode",
                 "particle_i", "particle_j", "mineral_i", "mineral_j", "grain_i", "grain_j",
                 "dfn_weakened", "load_N"]


def circle_stress(sim: Simulation, circles: list[dict]) -> np.ndarray:
    """PFC5 measurement-circle stress sigma = -(1/V) sum F (x) L, symmetrised [Pa].

    Sums over contacts whose contact point lies in the circle; F is the force on particle j,
    L = x_j - x_i, V = pi r^2 t; tension positive. Returns (K, 3): sxx, syy, sxy.
    """
    if not circles:
        return np.zeros((0, 3))
    pos = sim.pos
    ci, cj = sim.ci, sim.cj
    branch = pos[cj] - pos[ci]
    dist = np.hypot(branch[:, 0], branch[:, 1])
    nrm = branch / dist[:, None]
    gap = dist - sim.radius[ci] - sim.radius[cj]
    xc = pos[ci] + (sim.radius[ci] + 0.5 * gap)[:, None] * nrm
    fx, fy = sim.cout[K.O_FX], sim.cout[K.O_FY]
    out = np.zeros((len(circles), 3))
    for k, c in enumerate(circles):
        inside = (xc[:, 0] - c["x_m"]) ** 2 + (xc[:, 1] - c["y_m"]) ** 2 <= c["radius_m"] ** 2
        vol = math.pi * c["radius_m"] ** 2 * sim.thickness
        lx, ly = branch[inside, 0], branch[inside, 1]
        f_x, f_y = fx[inside], fy[inside]
        out[k, 0] = -np.sum(f_x * lx) / vol
        out[k, 1] = -np.sum(f_y * ly) / vol
        out[k, 2] = -0.5 * np.sum(f_x * ly + f_y * lx) / vol
    return out


@dataclass
class SCBExperiment:
    """Semi-circular bend test: two support rollers at (+-s/2, -r), a loading roller at
    (0, R + r) moving down at ``rate`` [m/s]; stops when the load has fallen below
    ``stop_fraction`` of the peak after the peak, or at ``max_disp`` [m] of roller travel.

    Geometry comes from the model's ``meta_json.geometry`` (``radius_m``, ``span_m``,
    ``notch_length_m``) unless given. The post-peak rule needs at least ``min_cracks`` breaks,
    so that an initial contact transient is not taken for the peak. Roller contacts: E* = ``roller_emod`` [Pa], k_n/k_s
    ``roller_kratio``, friction ``roller_mu``.
    """

    rate: float = 0.05
    stop_fraction: float = 0.7
    max_disp: float = 0.5e-3
    roller_radius: float = 2.5e-3
    roller_emod: float = 64e9
    roller_kratio: float = 1.0
    roller_mu: float = 0.0
    radius: float | None = None
    span: float | None = None
    notch: float | None = None
    circle_diameter: float = 1.25e-3
    circle_columns: tuple = (-1.25e-3, 0.0, 1.25e-3)
    support_columns: bool = True
    min_cracks: int = 1
    name: str = "scb"

    def _geometry(self, model: Model):
        geo = model.meta.get("geometry", {})
        radius = self.radius if self.radius is not None else geo.get("radius_m")
        span = self.span if self.span is not None else geo.get("span_m")
        notch = self.notch if self.notch is not None else geo.get("notch_length_m", 0.0)
        if radius is None or span is None:
            raise ValueError(f"{model.source}: SCB needs meta_json.geometry.radius_m and span_m "
                             "(or pass radius= and span=)")
        if not 0 < span < 2 * radius:
            raise ValueError(f"SCB span {span} m must lie in (0, 2R = {2 * radius} m)")
        return float(radius), float(span), float(notch)

    @property
    def settings(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if not k.startswith("_")}

    def boundaries(self, model: Model):
        radius, span, _ = self._geometry(model)
        r = self.roller_radius
        kw = dict(emod=self.roller_emod, kratio=self.roller_kratio, mu=self.roller_mu)
        # start the loading roller just touching the highest particle
        top = float(np.max(model.particle_pos[:, 1] + model.particle_radius))
        near = np.abs(model.particle_pos[:, 0]) < 3 * r
        if np.any(near):
            dx = model.particle_pos[near, 0]
            reach = model.particle_pos[near, 1] + np.sqrt(
                np.maximum((r + model.particle_radius[near]) ** 2 - dx**2, 0.0))
            top = float(reach.max()) - r
        def lowest(x0):  # centre height at which a roller below x0 first touches a particle
            dx = model.particle_pos[:, 0] - x0
            reach = model.particle_pos[:, 1] - np.sqrt(
                np.maximum((r + model.particle_radius) ** 2 - dx**2, 0.0))
            ok = np.abs(dx) < r + model.particle_radius
            return float(reach[ok].min()) if np.any(ok) else float(
                np.min(model.particle_pos[:, 1] - model.particle_radius)) - r

        return [
            Roller("load", (0.0, top + r), r, (0.0, -self.rate), **kw),
            Roller("support_left", (-span / 2, lowest(-span / 2)), r, **kw),
            Roller("support_right", (span / 2, lowest(span / 2)), r, **kw),
        ]

    def measure(self, sim: Simulation, reactions: np.ndarray) -> dict:
        load = -reactions[0, 1]
        return {"disp_m": float(sim.bdisp_total[0]), "load_N": float(load),
                "support_left_N": float(reactions[1, 1]),
                "support_right_N": float(reactions[2, 1])}

    def stop(self, history: list[dict]) -> str | None:
        last = history[-1]
        peak = max(row["load_N"] for row in history)
        if peak > 0 and last["broken"] >= self.min_cracks and \
                last["load_N"] < self.stop_fraction * peak and \
                last["disp_m"] > history[int(np.argmax([r["load_N"] for r in history]))]["disp_m"]:
            return "post_peak"
        if last["disp_m"] >= self.max_disp:
            return "max_displacement"
        return None

    def circles(self, model: Model) -> list[dict]:
        radius, span, notch = self._geometry(model)
        rc = 0.5 * self.circle_diameter
        out = []
        columns = [(f"c{k}", x) for k, x in enumerate(self.circle_columns)]
        if self.support_columns:
            columns += [("support_left", -span / 2), ("support_right", span / 2)]
        for col, x in columns:
            y = (notch if col.startswith("c") else 0.0) + rc
            while math.hypot(x, y) + rc <= radius:
                out.append({"id": len(out), "column": col, "x_m": x, "y_m": y, "radius_m": rc})
                y += self.circle_diameter
        return out


@dataclass
class RunResult:
    """What a run produced; ``history`` and ``cracks`` are DataFrames (docs/run-format.md)."""

    history: pd.DataFrame
    cracks: pd.DataFrame
    circles: pd.DataFrame
    summary: dict
    simulation: Simulation


def _checkpoint_path(checkpoint_dir) -> Path | None:
    return None if checkpoint_dir is None else Path(checkpoint_dir) / "checkpoint.npz"


def run_simulation(model: Model, experiment, *, dt_safety=0.4, damping=0.7, density_scale=1.0,
                   max_steps=10_000_000, record_every=200, circles=True, checkpoint_dir=None,
                   checkpoint_every=20_000, progress_every_s=10.0, out_dir=None,
                   specimen=None) -> RunResult:
    """Run ``experiment`` on ``model`` until its stop rule fires or ``max_steps``.

    Parameters
    ----------
    model : Model
    experiment : object
        See the module docstring (e.g. :class:`SCBExperiment`).
    dt_safety, damping, density_scale : float
        Time-step safety factor (<= 1), local damping alpha, uniform mass scaling.
    max_steps, record_every : int
        Step budget; history/circle sampling interval (steps). Stop rules are checked at
        every record.
    circles : bool
        Record measurement circles (``experiment.circles(model)``).
    checkpoint_dir : path, optional
        Where ``checkpoint.npz`` is written every ``checkpoint_every`` steps (rounded to a
        multiple of ``record_every``); an existing checkpoint is resumed from.
    out_dir : path, optional
        If given, the run files of docs/run-format.md are written there at the end.

    Returns
    -------
    RunResult
    """
    if record_every < 1 or max_steps < 1:
        raise ValueError("record_every and max_steps must be >= 1")
    t_start = time.perf_counter()
    boundaries = experiment.boundaries(model)
    sim = Simulation(model, boundaries, damping=damping, dt_safety=dt_safety,
                     density_scale=density_scale)
    sim.bdisp_total = np.zeros(len(boundaries))
    circle_list = experiment.circles(model) if circles else []
    history: list[dict] = []
    cracks: list[dict] = []
    circle_rows: list[dict] = []
    ck_every = max(record_every, (checkpoint_every // record_every) * record_every)
    ck_path = _checkpoint_path(checkpoint_dir)
    if ck_path is not None and ck_path.exists():
        with np.load(ck_path, allow_pickle=False) as npz:
            state = {k: npz[k] for k in npz.files}
        sim.set_state(state)
        sim.bdisp_total = state["bdisp_total"].copy()
        tables = json.loads(str(state["tables_json"]))
        history, cracks, circle_rows = tables["history"], tables["cracks"], tables["circles"]
        logger.info("resumed from %s at step %d", ck_path, sim.step)
    loads = {row["step"]: row["load_N"] for row in history}
    stop_reason = None if not history else experiment.stop(history)
    last_progress = time.perf_counter()
    steps_at_start = sim.step
    while stop_reason is None and sim.step < max_steps:
        n = min(record_every, max_steps - sim.step)
        step0 = sim.step
        disp_before = sim.bdisp_total.copy()
        react = sim.run(n)
        speeds = np.hypot(sim.bpar[:, K.BP_VX], sim.bpar[:, K.BP_VY])
        sim.bdisp_total = disp_before + speeds * n * sim.dt
        row = {"step": sim.step, "time_s": sim.time}
        row.update(experiment.measure(sim, react[-1]))
        row.setdefault("support_left_N", float("nan"))
        row.setdefault("support_right_N", float("nan"))
        e = sim.energies()
        row.update(broken=sim.broken_count(), kinetic_J=e["kinetic"], strain_J=e["strain"],
                   friction_J=e["friction"], damping_J=e["damping"],
                   boundary_work_J=e["boundary_work"], bond_break_J=e["bond_break"])
        history.append(row)
        loads[sim.step] = row["load_N"]
        step_load = (-react[:, 0, 1]) if react.shape[1] else np.zeros(n)
        new = sim.breaks_since(step0)
        for crack in sim.crack_rows(new, lambda s, sl=step_load, s0=step0: sl[s - s0]):
            crack["time_s"] = crack["step"] * sim.dt
            crack.pop("energy_J", None)
            cracks.append(crack)
        for k, s in enumerate(circle_stress(sim, circle_list)):
            circle_rows.append({"step": sim.step, "time_s": sim.time, "circle": k,
                                "sxx_Pa": s[0], "syy_Pa": s[1], "sxy_Pa": s[2]})
        stop_reason = experiment.stop(history)
        now = time.perf_counter()
        if now - last_progress >= progress_every_s:
            rate = (sim.step - steps_at_start) / (now - t_start)
            logger.info("step %d  t=%.4g s  load=%.4g N  broken=%d  %.0f steps/s", sim.step,
                        sim.time, row["load_N"], row["broken"], rate)
            last_progress = now
        if ck_path is not None and sim.step % ck_every == 0 and stop_reason is None:
            _write_checkpoint(ck_path, sim, history, cracks, circle_rows)
    if stop_reason is None:
        stop_reason = "max_steps"
    wall = time.perf_counter() - t_start
    hist = pd.DataFrame(history, columns=HISTORY_COLUMNS)
    crack_df = pd.DataFrame(cracks, columns=CRACK_COLUMNS)
    circ_df = pd.DataFrame(circle_rows, columns=["step", "time_s", "circle", "sxx_Pa",
                                                 "syy_Pa", "sxy_Pa"])
    ipk = int(hist["load_N"].idxmax()) if len(hist) else 0
    peak = hist.iloc[ipk] if len(hist) else None
    quasi = {}
    if peak is not None and not math.isnan(peak["support_left_N"]):
        sup = float(peak["support_left_N"] + peak["support_right_N"])
        quasi = {"load_N": float(peak["load_N"]), "support_sum_N": sup,
                 "rel_diff": abs(float(peak["load_N"]) - sup) / max(abs(float(peak["load_N"])),
                                                                    1e-300)}
    summary = {
        "experiment": experiment.name, "specimen": specimen or model.meta.get("specimen"),
        "particles": model.n_particles, "contacts": model.n_contacts, "dt_s": sim.dt,
        "dt_critical_s": sim.dt_critical, "steps": sim.step, "wall_s": wall,
        "particle_steps_per_s": (sim.step - steps_at_start) * model.n_particles / max(wall, 1e-9),
        "peak_load_N": float(peak["load_N"]) if peak is not None else None,
        "disp_at_peak_m": float(peak["disp_m"]) if peak is not None else None,
        "stop_reason": stop_reason, "quasi_static": quasi, "broken": sim.broken_count(),
        "settings": dict(experiment.settings, dt_safety=dt_safety, damping=damping,
                         density_scale=density_scale, record_every=record_every,
                         max_steps=max_steps),
        "provenance": provenance(None, model=model.source),
    }
    result = RunResult(hist, crack_df, circ_df, summary, sim)
    if out_dir is not None:
        write_run(out_dir, result, circle_list)
    if ck_path is not None and ck_path.exists():
        ck_path.unlink()
    return result


def _write_checkpoint(path: Path, sim: Simulation, history, cracks, circle_rows) -> None:
    state = sim.get_state()
    state["bdisp_total"] = sim.bdisp_total
    state["tables_json"] = np.array(json.dumps(
        {"history": history, "cracks": cracks, "circles": circle_rows},
        default=lambda o: o.item() if hasattr(o, "item") else str(o)))
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **state)


def write_run(out_dir, result: RunResult, circle_list: list[dict]) -> None:
    """Write history.csv, cracks.csv, circles.csv, circles.json, summary.json and
    final_state.npz (docs/run-format.md), each atomically."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sim = result.simulation
    write_csv(out / "history.csv", result.history)
    write_csv(out / "cracks.csv", result.cracks)
    write_csv(out / "circles.csv", result.circles)
    write_json(out / "circles.json", circle_list)
    write_json(out / "summary.json", result.summary)
    with atomic_path(out / "final_state.npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, particle_pos=sim.pos, particle_rot=sim.rot,
                                contact_state=sim.contact_state_model_order(),
                                contact_i=sim.model.contact_i, contact_j=sim.model.contact_j)
