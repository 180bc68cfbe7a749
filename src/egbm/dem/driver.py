"""A generic run driver: records, stop rule, checkpoints and the run files of docs/run-format.md.

An *experiment* is an :class:`egbm.dem.experiment.Experiment` (SCB, UCS: :mod:`egbm.experiments`):
its boundaries, its measurements, its stop rule and its loading protocol.

"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from egbm.dem import kernels as K
from egbm.dem.checkpoint import (
    CheckpointError,
    decode_tables,
    encode_tables,
    previous_path,
    read_checkpoint,
    write_checkpoint,
)
from egbm.dem.engine import Simulation
from egbm.dem.model_file import Model
from egbm.io import atomic_path, provenance, write_csv, write_json
from egbm.settings import MAX_STEPS, RunSettings

logger = logging.getLogger(__name__)

#: defaults of the run settings: egbm.settings.RunSettings (one place)
_DEFAULT = RunSettings()

HISTORY_COLUMNS = ["step", "time_s", "disp_m", "load_N", "support_left_N", "support_right_N",
                   "broken", "kinetic_J", "strain_J", "friction_J", "damping_J",
                   "boundary_work_J", "bond_break_J"]
CRACK_COLUMNS = ["step", "time_s", "x_m", "y_m", "nx", "ny", "size_m", "kind", "mode",
                 "particle_i", "particle_j", "mineral_i", "mineral_j", "grain_i", "grain_j",
                 "dfn_weakened", "load_N", "fn_N", "fs_N", "moment_Nm"]


def circle_stress(sim: Simulation, circles: list[dict], *, near: CircleRaster | None = None
                  ) -> np.ndarray:
    """PFC5 measurement-circle stress sigma = -(1/V) sum F (x) L, symmetrised [Pa].

    Sums over contacts whose contact point lies in the circle; F is the force on particle j,
    L = x_j - x_i, V = pi r^2 t; tension positive. Returns (K, 3): sxx, syy, sxy.
    ``near`` (a :class:`CircleRaster` of the same circles with the particles' margin)
    restricts the work to the contacts whose midpoints fall in raster cells near a circle;
    the contacts that pass the exact test and their order are the same, so the result is
    bitwise the same, about 4x faster at paper resolution.
    """
    if not circles:
        return np.zeros((0, 3))
    pos = sim.pos
    ci, cj = sim.ci, sim.cj
    fx, fy = sim.cout[K.O_FX], sim.cout[K.O_FY]
    if near is not None:
        # the contact point lies within the raster's margin of the midpoint of the centres
        keep = near.candidates(0.5 * (pos[ci] + pos[cj]))
        ci, cj, fx, fy = ci[keep], cj[keep], fx[keep], fy[keep]
    branch = pos[cj] - pos[ci]
    dist = np.hypot(branch[:, 0], branch[:, 1])
    nrm = branch / dist[:, None]
    gap = dist - sim.radius[ci] - sim.radius[cj]
    xc = pos[ci] + (sim.radius[ci] + 0.5 * gap)[:, None] * nrm
    # every circle's membership test at once, and every contact's products once: each circle
    # then sums the same numbers in the same order as a test and a product per circle would
    cx = np.array([c["x_m"] for c in circles], float)
    cy = np.array([c["y_m"] for c in circles], float)
    r2 = np.array([c["radius_m"] ** 2 for c in circles], float)
    inside = (xc[None, :, 0] - cx[:, None]) ** 2 + (xc[None, :, 1] - cy[:, None]) ** 2 \
        <= r2[:, None]
    lx, ly = branch[:, 0], branch[:, 1]
    pxx, pyy, pxy = fx * lx, fy * ly, fx * ly + fy * lx
    out = np.zeros((len(circles), 3))
    for k, c in enumerate(circles):
        sel = inside[k]
        vol = math.pi * c["radius_m"] ** 2 * sim.thickness
        out[k, 0] = -np.sum(pxx[sel]) / vol
        out[k, 1] = -np.sum(pyy[sel]) / vol
        out[k, 2] = -0.5 * np.sum(pxy[sel]) / vol
    return out


class CircleRaster:
    """A boolean raster over the circles' bounding box whose cells come within ``margin`` [m]
    of a circle: a cheap, conservative pre-filter of contact midpoints for
    :func:`circle_stress`. A contact point lies within (R_max - R_min) / 2 of the midpoint of
    the two centres, which is the margin to give."""

    def __init__(self, circles: list[dict], *, margin: float = 0.0):
        if not margin >= 0:
            raise ValueError(f"CircleRaster: margin must be >= 0 m, got {margin}")
        centres = np.array([[c["x_m"], c["y_m"]] for c in circles], float)
        radii = np.array([c["radius_m"] for c in circles], float) + float(margin)
        self.cell = 0.5 * float(radii.min())
        self.origin = (centres - radii[:, None]).min(axis=0) - self.cell
        top = (centres + radii[:, None]).max(axis=0) + self.cell
        shape = np.ceil((top - self.origin) / self.cell).astype(int) + 1
        gx = self.origin[0] + (np.arange(shape[0]) + 0.5) * self.cell
        gy = self.origin[1] + (np.arange(shape[1]) + 0.5) * self.cell
        X, Y = np.meshgrid(gx, gy, indexing="ij")
        # a cell touches a circle when its centre is within r + half the cell diagonal
        reach = radii + self.cell * math.sqrt(0.5)
        mask = np.zeros(shape, bool)
        for (x0, y0), r in zip(centres, reach, strict=True):
            mask |= (X - x0) ** 2 + (Y - y0) ** 2 <= r * r
        self.mask = mask

    def candidates(self, points: np.ndarray) -> np.ndarray:
        """Indices (ascending) of the points in cells that touch a circle."""
        idx = np.floor((points - self.origin) / self.cell).astype(np.int64)
        ok = ((idx[:, 0] >= 0) & (idx[:, 0] < self.mask.shape[0]) & (idx[:, 1] >= 0)
              & (idx[:, 1] < self.mask.shape[1]))
        hit = np.zeros(len(points), bool)
        hit[ok] = self.mask[idx[ok, 0], idx[ok, 1]]
        return np.flatnonzero(hit)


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


def run_simulation(model: Model, experiment, *, dt_safety=_DEFAULT.dt_safety,
                   damping=_DEFAULT.damping, density_scale=_DEFAULT.density_scale,
                   damping_memory_transits=_DEFAULT.damping_memory_transits,
                   mass_scaling_quantile=_DEFAULT.mass_scaling_quantile, max_steps=MAX_STEPS,
                   record_every=_DEFAULT.record_every, circles=True, checkpoint_dir=None,
                   checkpoint_every=_DEFAULT.checkpoint_every, progress_every_s=10.0,
                   out_dir=None, specimen=None,
                   quasi_static_tolerance=_DEFAULT.quasi_static_tolerance, observers=(),
                   static_start_fraction=_DEFAULT.static_start_fraction,
                   static_jump_fraction=_DEFAULT.static_jump_fraction, branch_state_out=None,
                   branch_from=None, pause_fraction=None, continuation_out=None) -> RunResult:
    """Run ``experiment`` on ``model`` until its stop rule fires or ``max_steps``.

    Parameters
    ----------
    model : Model
    experiment : Experiment
        :class:`egbm.dem.experiment.Experiment` (e.g. :class:`egbm.experiments.scb.SCBExperiment`).
    dt_safety, damping, density_scale : float
        Time-step safety factor (<= 1), local damping alpha, uniform mass scaling.
    mass_scaling_quantile : float, optional
        Per-particle density scaling to this quantile of the particles' stable steps
        (:class:`Simulation`); None: off.
    damping_memory_transits : float
        0: classic local damping. > 0: relative local damping whose running-mean memory is
        this many wave transit times (:meth:`Simulation.set_damping_memory`).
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
    specimen : str, optional
        Specimen id for the summary (default: the model's).
    quasi_static_tolerance : float
        Relative load/support-sum difference at the peak accepted as quasi-static.
    observers : sequence
        Read-only observers (snapshots, a progress bar; :mod:`egbm.dem.observers`), called at
        every record and once at the end, before summary.json is written.
    static_start_fraction : float, optional
        Solve the elastic phase statically (:func:`egbm.dem.static.static_start`) and start
        the explicit run at this fraction of the predicted first-break load P1, in (0, 1);
        None or 0: explicit from zero load. Needs an experiment with ``static_loading``
        (SCB). ``max_steps`` then counts the explicit steps after the start.
    static_jump_fraction : float, optional
        Jump every quiet stretch of the explicit run (no break for
        :data:`egbm.dem.static.JUMP_QUIET_TRANSITS` wave transits, a steady roller, the load
        rising) along its static solution to this fraction of the predicted roller travel to
        the next break (:func:`egbm.dem.static.static_jump`), in (0, 1); None or 0: no jumps.
        The jumped steps count in the step and time columns, not in ``steps``.
    branch_state_out : path, optional
        Write this run's branch point there (:mod:`egbm.dem.branch`): its state at the last
        record before the first break of a DFN-weakened contact, or at its end.
    branch_from : path, optional
        A parent run's branch file: where :func:`egbm.dem.branch.branch_check` allows it, the
        run continues from the parent's state instead of computing the same steps again (the
        run files are the same either way); otherwise it runs from the start and logs why.
        The summary's ``branch`` says which. An own checkpoint is resumed from first. A
        parent's continuation file (``continuation_out``) can be branched from the same way;
        when the parent had passed its branch point, this run's branch point is the parent's
        (the ``branch_state.npz`` beside the file), since its own would come after a
        DFN-weakened break.
    pause_fraction : float, optional
        Stop computing once the load has fallen below this fraction of the peak after it (the
        stop rule with this fraction; ``stop_reason`` "paused"), without changing the run's
        settings: a paused run is the prefix of the run to its own stop rule, which may go on
        from ``continuation_out`` (a calibration trial needs only P_max; the study run of the
        same model continues where the trial paused).
    continuation_out : path, optional
        Write the run's end state there (paused or stopped), in the branch-file format with
        the run's settings (:func:`egbm.dem.branch.write_branch_state`).

    Returns
    -------
    RunResult
    """
    if record_every < 1 or max_steps < 1:
        raise ValueError("record_every and max_steps must be >= 1")
    if static_jump_fraction and not 0.0 < static_jump_fraction < 1.0:
        raise ValueError(f"static_jump_fraction must lie in (0, 1) (or be None/0 for no "
                         f"jumps), got {static_jump_fraction}")
    if static_jump_fraction and not experiment.supports_static_start:
        experiment.static_loading(None)  # raises: names the experiment
    if static_start_fraction:
        if not 0.0 < static_start_fraction < 1.0:
            raise ValueError(f"static_start_fraction must lie in (0, 1) (or be None/0 for the "
                             f"explicit start), got {static_start_fraction}")
        if not experiment.supports_static_start:
            experiment.static_loading(None)  # raises: names the experiment
    pause_rule = None
    if pause_fraction is not None:
        if not 0.0 < pause_fraction < 1.0:
            raise ValueError(f"pause_fraction must lie in (0, 1) (or be None), got "
                             f"{pause_fraction}")
        import dataclasses

        pause_rule = dataclasses.replace(experiment, stop_fraction=float(pause_fraction))
    t_start = time.perf_counter()
    boundaries = experiment.boundaries(model)
    fixed = experiment.fixed_particles(model)
    sim = Simulation(model, boundaries, damping=damping, dt_safety=dt_safety,
                     density_scale=density_scale, fixed=fixed,
                     mass_scaling_quantile=mass_scaling_quantile)
    sim.bdisp_total = np.zeros(len(boundaries))
    experiment.prepare(sim)
    if damping_memory_transits:  # set_damping_memory refuses negative or non-finite values
        sim.set_damping_memory(damping_memory_transits * experiment.transit_time())
    circle_list = experiment.circles(model) if circles else []
    rad = model.particle_radius
    circle_raster = (CircleRaster(circle_list, margin=0.5 * float(rad.max() - rad.min()))
                     if circle_list else None)
    history: list[dict] = []
    cracks: list[dict] = []
    circle_rows: list[dict] = []
    static_info = None
    jumps: list[dict] = []
    timing = {"setup_s": time.perf_counter() - t_start}
    ck_every = max(record_every, (checkpoint_every // record_every) * record_every)
    ck_path = _checkpoint_path(checkpoint_dir)
    # everything that shapes the run's files: a branch must be taken with the same
    run_settings = dict(experiment.settings, dt_safety=dt_safety, damping=damping,
                        density_scale=density_scale,
                        damping_memory_transits=damping_memory_transits,
                        damping_memory_s=sim.damping_memory,
                        mass_scaling_quantile=mass_scaling_quantile, record_every=record_every,
                        max_steps=max_steps, static_start_fraction=static_start_fraction,
                        static_jump_fraction=static_jump_fraction)
    branch_settings = dict(run_settings, circles=bool(circle_list))
    branch_info = None
    resumed = False
    if ck_path is not None and (ck_path.exists() or previous_path(ck_path).exists()):
        try:
            state, used = read_checkpoint(ck_path)
            sim.set_state(state)
        except (CheckpointError, ValueError, KeyError) as exc:
            # A run is deterministic, so starting again gives the same result; continuing from
            # a state we cannot trust would not.
            logger.warning("cannot resume (%s); starting the run from step 0", exc)
        else:
            history, cracks, circle_rows, static_info, jumps = _restored_tables(
                sim, experiment, state)
            resumed = True
            logger.info("resumed from %s at step %d", used, sim.step)
    if branch_from is not None and not resumed:
        branch_info = _take_branch(sim, experiment, model, branch_from, branch_settings)
        if branch_info.get("taken"):
            history, cracks, circle_rows, static_info, jumps = branch_info.pop("restored")
    if static_start_fraction and not history:
        from egbm.dem.static import StaticSolveError, static_start

        t_static = time.perf_counter()
        try:
            static_info, history = static_start(sim, experiment, float(static_start_fraction),
                                                record_every=record_every)
        except StaticSolveError as exc:
            # the model has no unique static solution (e.g. loose clusters held only by
            # sliding contacts): run the explicit protocol from zero, and say so
            logger.warning("static start not possible, running explicitly from zero: %s", exc)
            static_info = {"fraction": float(static_start_fraction), "error": str(exc)}
        else:
            experiment.start_static(static_info)
        timing["static_s"] = time.perf_counter() - t_static
    stop_reason = None if not history else experiment.stop(history)
    last_progress = time.perf_counter()
    steps_at_start = sim.step
    # the explicit steps are counted from the (static or zero) start
    step_origin = static_info.get("start_step", 0) if static_info else 0
    step_limit = step_origin + max_steps
    t_explicit = time.perf_counter()
    row_wall = []  # wall clock at every explicit record (per-phase timing)
    jump_s = 0.0
    branch_point = None
    if branch_state_out is not None:
        branch_point = _BranchPoint(Path(branch_state_out), model, branch_settings)
        inherited = None
        if branch_info and branch_info.get("taken"):
            from egbm.dem.branch import BRANCH_FILE

            inherited = Path(branch_from).with_name(BRANCH_FILE)
        branch_point.start(sim, history, cracks, circle_rows, static_info, jumps,
                           inherited=inherited, resumed=resumed)
    while stop_reason is None and sim.step < step_limit:
        n = min(record_every, step_limit - sim.step)
        experiment.control(sim, history, n)
        step0 = sim.step
        disp_before = sim.bdisp_total.copy()
        react = sim.run(n)
        speeds = np.hypot(sim.bpar[:, K.BP_VX], sim.bpar[:, K.BP_VY])
        sim.bdisp_total = disp_before + speeds * n * sim.dt
        row = {"step": sim.step, "time_s": sim.time}
        row.update(experiment.measure(sim, react))
        row.setdefault("support_left_N", float("nan"))
        row.setdefault("support_right_N", float("nan"))
        e = sim.energies()
        row.update(broken=sim.broken_count(), kinetic_J=e["kinetic"], strain_J=e["strain"],
                   friction_J=e["friction"], damping_J=e["damping"],
                   boundary_work_J=e["boundary_work"], bond_break_J=e["bond_break"])
        history.append(row)
        step_load = experiment.step_load(react) if react.shape[1] else np.zeros(n)
        new = sim.breaks_since(step0)
        for crack in sim.crack_rows(new, lambda s, sl=step_load, s0=step0: sl[s - s0]):
            crack["time_s"] = crack["step"] * sim.dt
            crack.pop("energy_J", None)
            cracks.append(crack)
        for k, s in enumerate(circle_stress(sim, circle_list, near=circle_raster)):
            circle_rows.append({"step": sim.step, "time_s": sim.time, "circle": k,
                                "sxx_Pa": s[0], "syy_Pa": s[1], "sxy_Pa": s[2]})
        stop_reason = experiment.stop(history)
        if pause_rule is not None and stop_reason is None \
                and pause_rule.stop(history) == "post_peak":
            stop_reason = "paused"
        if static_jump_fraction and stop_reason is None:
            t_jump = time.perf_counter()
            started = bool(static_info and "error" not in static_info)
            jumped = _try_jump(sim, experiment, history, jumps, float(static_jump_fraction),
                               record_every, started_static=started,
                               start_stiffness=static_info["stiffness_N_m"] if started else None)
            jump_s += time.perf_counter() - t_jump
            if jumped:
                history.extend(jumped)
                stop_reason = experiment.stop(history)
        for observer in observers:
            observer.on_record(sim, history)
        now = time.perf_counter()
        row_wall.append((sim.step, now))
        if now - last_progress >= progress_every_s:
            rate = (sim.step - steps_at_start) / (now - t_start)
            logger.info("step %d  t=%.4g s  load=%.4g N  broken=%d  %.0f steps/s", sim.step,
                        sim.time, row["load_N"], row["broken"], rate)
            last_progress = now
        if branch_point is not None and not branch_point.written and branch_point.weak_pairs:
            branch_point.record(sim, history, cracks, circle_rows, static_info, jumps)
        if ck_path is not None and (sim.step - step_origin) % ck_every == 0 \
                and stop_reason is None:
            _write_checkpoint(ck_path, sim, history, cracks, circle_rows, static_info, jumps)
    if stop_reason is None:
        stop_reason = "max_steps"
    if branch_point is not None:
        branch_point.finish(sim, history, cracks, circle_rows, static_info, jumps)
    if continuation_out is not None:
        from egbm.dem.branch import write_branch_state

        end = sim.get_state()
        end["bdisp_total"] = np.array(sim.bdisp_total, copy=True)
        write_branch_state(continuation_out, end,
                           _tables(history, cracks, circle_rows, static_info, jumps),
                           model=model, settings=branch_settings,
                           reason=f"the run's end at step {sim.step} ({stop_reason})")
    wall = time.perf_counter() - t_start
    extra_columns = [k for k in (history[0] if history else {}) if k not in HISTORY_COLUMNS]
    hist = pd.DataFrame(history, columns=HISTORY_COLUMNS + extra_columns)
    crack_df = pd.DataFrame(cracks, columns=CRACK_COLUMNS)
    circ_df = pd.DataFrame(circle_rows, columns=["step", "time_s", "circle", "sxx_Pa",
                                                 "syy_Pa", "sxy_Pa"])
    ipk = int(hist["load_N"].idxmax()) if len(hist) else 0
    peak = hist.iloc[ipk] if len(hist) else None
    if row_wall:
        peak_step = int(peak["step"]) if peak is not None else row_wall[-1][0]
        t_peak = next((t for s_, t in row_wall if s_ >= peak_step), row_wall[-1][1])
        timing.update(first_window_s=row_wall[0][1] - t_explicit,
                      explicit_pre_peak_s=t_peak - t_explicit,
                      explicit_post_peak_s=row_wall[-1][1] - t_peak)
    if static_jump_fraction:
        timing["static_jumps_s"] = jump_s  # inside the explicit phases' times
    jumped_steps = sum(j["steps"] for j in jumps if j["taken"])
    quasi = {}
    if peak is not None and not math.isnan(peak["support_left_N"]):
        quasi = quasi_static_difference(float(peak["load_N"]), float(peak["support_left_N"]),
                                        float(peak["support_right_N"]),
                                        tolerance=quasi_static_tolerance)
        quasi.update(step=int(peak["step"]), window_steps=int(record_every))
    summary = {
        "experiment": experiment.name, "specimen": specimen or model.meta.get("specimen"),
        "particles": model.n_particles, "contacts": model.n_contacts, "dt_s": sim.dt,
        "dt_critical_s": sim.dt_critical, "steps": sim.step - step_origin - jumped_steps,
        "wall_s": wall,
        "particle_steps_per_s": ((sim.step - steps_at_start - jumped_steps) * model.n_particles
                                 / max(wall, 1e-9)),
        "peak_load_N": float(peak["load_N"]) if peak is not None else None,
        "disp_at_peak_m": float(peak["disp_m"]) if peak is not None else None,
        "stop_reason": stop_reason, "quasi_static": quasi, "broken": sim.broken_count(),
        "added_mass_fraction": sim.added_mass_fraction,
        "settings": run_settings,
        "timing": timing,
        "provenance": provenance(None, model=model.source),
    }
    if static_info is not None:
        summary["static_start"] = static_info
    if branch_info is not None:
        summary["branch"] = branch_info
    if branch_point is not None:
        summary["branch_point"] = branch_point.summary()
    if pause_fraction is not None:
        summary["pause_fraction"] = float(pause_fraction)
    if static_jump_fraction:
        summary["static_jumps"] = {
            "fraction": float(static_jump_fraction),
            "taken": sum(1 for j in jumps if j["taken"]),
            "declined": sum(1 for j in jumps if not j["taken"]), "jumped_steps": jumped_steps,
            "solve_s": float(sum(j.get("solve_s", 0.0) for j in jumps)), "records": jumps}
    if len(hist):
        summary.update(experiment.summarise(hist, sim))
    result = RunResult(hist, crack_df, circ_df, summary, sim)
    for observer in observers:
        observer.on_finish(out_dir)
    if out_dir is not None:
        write_run(out_dir, result, circle_list)
    if ck_path is not None:
        for done in (ck_path, previous_path(ck_path)):
            done.unlink(missing_ok=True)
    return result


def quasi_static_difference(load: float, support_left: float, support_right: float, *,
                            tolerance: float = 0.02) -> dict:
    """Relative difference between the load and the sum of the support reactions.

    In static equilibrium (no body forces) the loading-roller reaction P equals the sum of the
    two vertical support reactions; the difference is the specimen's net inertial force.

    Parameters
    ----------
    load, support_left, support_right : float
        P and the two vertical support reactions [N], all positive in compression (window
        averages in a run).
    tolerance : float
        Accepted relative difference.

    Returns
    -------
    dict
        ``load_N``, ``support_sum_N``, ``rel_diff`` = |P - (S_l + S_r)| / |P| (inf if P = 0),
        ``tolerance``, ``passed``.
    """
    support = float(support_left) + float(support_right)
    rel = abs(float(load) - support) / abs(float(load)) if load != 0 else math.inf
    return {"load_N": float(load), "support_sum_N": support, "rel_diff": rel,
            "tolerance": float(tolerance), "passed": bool(rel <= tolerance)}


def _try_jump(sim, experiment, history: list[dict], jumps: list[dict], fraction: float,
              record_every: int, *, started_static: bool,
              start_stiffness: float | None = None) -> list[dict]:
    """A static jump (:func:`egbm.dem.static.static_jump`) where the run is in a quiet stretch:
    no break for the last JUMP_QUIET_TRANSITS transits, the roller at a steady speed and the
    load rising over them, in a stretch not yet tried (a stretch is the run between two
    breaks; a static start hands over just below the first break, so its first stretch is
    not tried). A try declined because the run was not yet loading elastically is repeated,
    once the load's slope over the quiet window matches the stiffness that try found, at most
    JUMP_RETRIES times, and not where the next break the try predicted is now too close. A
    first try waits while the slope is outside 0.7-1.15 x the last stiffness solved (the run
    still rebounds from its last breaks; cracks lower the stiffness a little, a few percent per
    stretch in the study). Appends each try's record
    to ``jumps`` and returns the jumped stretch's history rows ([] when nothing changed)."""
    from egbm.dem.static import (
        JUMP_MARGIN_TRANSITS,
        JUMP_MIN_TRANSITS,
        JUMP_QUIET_TRANSITS,
        JUMP_RETRIES,
        JUMP_SLOPE_TOLERANCE,
        static_jump,
    )

    last = history[-1]
    broken = int(last["broken"])
    tried = [j for j in jumps if j["broken"] == broken]
    if not jumps and started_static and broken == 0:
        return []
    if tried and not (tried[-1].get("retry") and len(tried) < JUMP_RETRIES):
        return []
    transit_steps = experiment.transit_time() / sim.dt
    first_step = last["step"] - JUMP_QUIET_TRANSITS * transit_steps
    if history[0]["step"] > first_step:
        return []
    window = [row for row in history if row["step"] >= first_step]
    start = window[0]
    rate = float(last.get("velocity_m_s", 0.0))
    if not (len(window) >= 3 and rate > 0 and start["broken"] == broken
            and all(abs(row.get("velocity_m_s", 0.0) - rate) <= 1e-9 * rate for row in window)
            and last["load_N"] > start["load_N"]):
        return []
    slope = float(np.polyfit([row["disp_m"] for row in window],
                             [row["load_N"] for row in window], 1)[0])
    if tried:
        if abs(slope / tried[-1]["stiffness_N_m"] - 1.0) > JUMP_SLOPE_TOLERANCE:
            return []  # still relaxing: wait (no solve) until the slope matches the stiffness
        travelled = float(last["disp_m"]) - tried[-1]["disp_m"]
        if tried[-1]["d_break_m"] - travelled < (JUMP_MIN_TRANSITS + JUMP_MARGIN_TRANSITS) * \
                transit_steps * rate * sim.dt:
            return []  # the break that try predicted is now too close to jump
    else:
        known = [j["stiffness_N_m"] for j in jumps if "stiffness_N_m" in j]
        reference = known[-1] if known else start_stiffness
        if reference and not 0.7 * reference <= slope <= 1.15 * reference:
            return []
    record, rows = static_jump(sim, experiment, fraction, rate=rate,
                               transit_steps=transit_steps, record_every=record_every,
                               last_row=last, measured_slope=slope)
    record["broken"] = broken
    jumps.append(record)
    if not record["taken"]:
        logger.info("static jump at step %d declined: %s", record["step"],
                    record.get("reason", "")[:160])
    return rows


def _restored_tables(sim: Simulation, experiment, state: dict):
    """Set the driver's side of a restored state (a checkpoint or a parent's branch point):
    the roller travel, the tables and the experiment's static start. Returns (history, cracks,
    circle rows, static start, jumps)."""
    sim.bdisp_total = np.asarray(state["bdisp_total"]).copy()
    tables = decode_tables(state["tables_json"])
    static_info = tables.get("static_start")
    if static_info and "error" not in static_info:
        experiment.start_static(static_info)
    return (tables["history"], tables["cracks"], tables["circles"], static_info,
            tables.get("jumps") or [])


def _take_branch(sim: Simulation, experiment, model: Model, path, settings: dict) -> dict:
    """Continue from a parent's branch point where :func:`egbm.dem.branch.branch_check`
    allows it. Returns the summary's ``branch`` entry; when taken, ``restored`` holds the
    tables (popped by the caller)."""
    from egbm.dem.branch import branch_check, read_branch_state

    entry = {"from": str(path), "taken": False}
    try:
        state, tables, info = read_branch_state(path)
    except (CheckpointError, FileNotFoundError, ValueError, KeyError) as exc:
        entry["reason"] = f"unreadable branch state: {exc}"
    else:
        ok, reason, n_differ = branch_check(info, tables, model=model, settings=settings)
        entry.update(differing_contacts=n_differ, parent_reason=info.get("reason"))
        if ok:
            try:
                sim.set_state(state)  # leaves the simulation unchanged when it refuses
            except ValueError as exc:
                ok, reason = False, str(exc)
        if ok:
            entry.update(taken=True, step=int(sim.step),
                         restored=_restored_tables(sim, experiment, state))
            logger.info("continuing from the branch point of %s at step %d (%d contacts "
                        "differ only in strength)", path, sim.step, n_differ)
            return entry
        entry["reason"] = reason
    logger.warning("not branching from %s: %s; running from the start", path, entry["reason"])
    return entry


class _BranchPoint:
    """Holds the run's state at every record until a DFN-weakened contact breaks, then writes
    the state of the record before (:mod:`egbm.dem.branch`); a model without weakened contacts
    holds nothing and writes its last record. Holding costs a state copy per record: the 19
    paper-resolution DFN-on runs took +1.9 % and -1.6 % of job time in two studies against runs
    without it (2026-12-19), within the machine's scatter.

    A run that starts past a weakened break (resumed from its own checkpoint, or continued
    from a parent's end state) can not hold its branch point any more: it keeps the file it
    wrote before the interruption, or takes the parent's (``inherited``), which lies on the
    same trajectory; with neither it writes its end and says so (a child then declines it)."""

    def __init__(self, path: Path, model: Model, settings: dict):
        from egbm.dem.branch import weakened_contacts

        self.path, self.model, self.settings = path, model, settings
        weak = weakened_contacts(model)
        self.weak_pairs = {(int(i), int(j)) for i, j in zip(model.contact_i[weak],
                                                            model.contact_j[weak])}
        self.held = None
        self.written = False
        self.step = None
        self.reason = None
        self.source = None

    def _weak(self, cracks) -> list[int]:
        return [int(c["step"]) for c in cracks
                if (int(c["particle_i"]), int(c["particle_j"])) in self.weak_pairs]

    def start(self, sim, history, cracks, circle_rows, static_info, jumps, *, inherited=None,
              resumed=False):
        """Hold the start state, or, where the run starts past a weakened break, adopt the
        branch point written before (own, on a resume) or the parent's (``inherited``)."""
        if not self._weak(cracks):
            self.hold(sim, history, cracks, circle_rows, static_info, jumps)
            return
        from egbm.dem.branch import branch_check, read_branch_state

        candidates = ([self.path] if resumed else []) + ([Path(inherited)] if inherited else [])
        for candidate in candidates:
            try:
                state, tables, info = read_branch_state(candidate)
            except (CheckpointError, FileNotFoundError, ValueError, KeyError):
                continue
            # a point this run's own DFN-off child could take (the same settings, model and
            # strengths check as a branch)
            if not branch_check(info, tables, model=self.model, settings=self.settings)[0]:
                continue
            if candidate != self.path:
                from egbm.dem.branch import write_branch_state

                write_branch_state(self.path, {k: v for k, v in state.items()
                                               if k != "tables_json"}, tables,
                                   model=self.model, settings=self.settings,
                                   reason=info.get("reason", ""))
                self.source = str(candidate)
            self.step, self.reason, self.written = int(state["step_int"]), info.get("reason"), True
            return
        self.hold(sim, history, cracks, circle_rows, static_info, jumps)
        self.write(f"the run started past a DFN-weakened break (step {min(self._weak(cracks))}) "
                   "and found no branch point from before it: its start state")

    def hold(self, sim, history, cracks, circle_rows, static_info, jumps):
        state = sim.get_state()
        state["bdisp_total"] = np.array(sim.bdisp_total, copy=True)
        self.held = (state, len(history), len(cracks), len(circle_rows), static_info,
                     len(jumps), history, cracks, circle_rows, jumps)

    def record(self, sim, history, cracks, circle_rows, static_info, jumps):
        """After a record: write the held state if this record broke a weakened contact,
        else hold this record's state."""
        weak = self._weak(cracks[self.held[2]:])
        if weak:
            self.write(f"the record before the first break of a DFN-weakened contact (step "
                       f"{min(weak)})")
        else:
            self.hold(sim, history, cracks, circle_rows, static_info, jumps)

    def finish(self, sim, history, cracks, circle_rows, static_info, jumps):
        """At the run's end: write the held state if nothing was written yet."""
        if self.written:
            return
        if not self.weak_pairs:  # nothing held per record: the end is the branch point
            self.hold(sim, history, cracks, circle_rows, static_info, jumps)
        self.write("no DFN-weakened contact broke: the run's last record")

    def write(self, reason: str) -> None:
        from egbm.dem.branch import write_branch_state

        state, nh, nc, nr, static_info, nj, history, cracks, circle_rows, jumps = self.held
        tables = _tables(history[:nh], cracks[:nc], circle_rows[:nr], static_info, jumps[:nj])
        write_branch_state(self.path, state, tables, model=self.model, settings=self.settings,
                           reason=reason)
        self.step, self.reason, self.written, self.held = int(state["step_int"]), reason, True, None

    def summary(self) -> dict:
        out = {"file": self.path.name, "step": self.step, "reason": self.reason}
        if self.source:
            out["from"] = self.source
        return out


def _write_checkpoint(path: Path, sim: Simulation, history, cracks, circle_rows,
                      static_info=None, jumps=()) -> None:
    state = sim.get_state()
    state["bdisp_total"] = sim.bdisp_total
    state["tables_json"] = encode_tables(_tables(history, cracks, circle_rows, static_info,
                                                 jumps))
    write_checkpoint(path, state)


def _tables(history, cracks, circle_rows, static_info, jumps) -> dict:
    """The driver's tables as a checkpoint or a branch point stores them
    (:func:`_restored_tables` reads them back)."""
    return {"history": history, "cracks": cracks, "circles": circle_rows,
            "static_start": static_info, "jumps": list(jumps)}


def write_run(out_dir, result: RunResult, circle_list: list[dict]) -> None:
    """Write history.csv, cracks.csv, circles.csv, circles.json, summary.json and
    final_state.npz (docs/run-format.md), each atomically."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # a rerun over a finished run drops the old completion marker first, so that a job killed
    # among the writes leaves no summary.json beside a mix of old and new files
    (out / "summary.json").unlink(missing_ok=True)
    sim = result.simulation
    write_csv(out / "history.csv", result.history)
    write_csv(out / "cracks.csv", result.cracks)
    write_csv(out / "circles.csv", result.circles)
    write_json(out / "circles.json", circle_list)
    with atomic_path(out / "final_state.npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, particle_pos=sim.pos, particle_rot=sim.rot,
                                contact_state=sim.contact_state_model_order(),
                                contact_i=sim.model.contact_i, contact_j=sim.model.contact_j)
    # summary.json last: a run directory that has it is complete.
    write_json(out / "summary.json", result.summary)
