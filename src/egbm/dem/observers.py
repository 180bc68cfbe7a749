"""Observers of a run: objects :func:`egbm.dem.driver.run_simulation` calls at every record.

An observer has ``on_record(sim, history)``, called after each record window once its history
row is appended, and ``on_finish(out_dir)``, called once the run has stopped and before
summary.json is written (``out_dir`` is None when the run writes no files). Observers only read
the simulation, so a run with and without them gives the same results.

- :class:`SnapshotRecorder` keeps the particle and contact state every N records and writes
  ``snapshots.npz`` (docs/run-format.md) for :mod:`egbm.analysis.vtk`.
- :class:`ProgressBar` shows a tqdm bar (step, load, breaks) on a terminal.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from egbm.io import atomic_path

SNAPSHOT_FILE = "snapshots.npz"
SNAPSHOT_VERSION = 1


class SnapshotRecorder:
    """Keep the state every ``every`` records (float32) and write it as compressed NPZ.

    Arrays written (k frames, N particles, P model contacts, model order throughout):
    ``step`` (k,) int64, ``time_s`` (k,), ``pos_m`` (k, N, 2), ``vel_m_s`` (k, N, 2),
    ``rot_rad`` (k, N), ``spin_rad_s`` (k, N), ``contact_state`` (k, P) int8 (as in
    final_state.npz: 0 never bonded, 1 broken in tension, 2 broken in shear, 3 bonded), ``contact_fn_N`` (k, P)
    (normal force of the bond or joint, plus the linear part of a parallel bond, tension
    negative as in contact-laws.md), and ``snapshot_version``. The first record is always
    kept, so a run has at least one frame.

    Parameters
    ----------
    every : int
        Keep one record in ``every`` (>= 1).
    """

    def __init__(self, every: int):
        if int(every) < 1:
            raise ValueError(f"snapshot interval {every}; expected a whole number of records >= 1")
        self.every = int(every)
        self.frames: list[dict] = []

    def on_record(self, sim, history) -> None:
        if (len(history) - 1) % self.every:
            return
        fn = np.empty(sim.n_persistent, np.float32)
        fn[sim.p_order] = sim.contact_normal_force_p()
        self.frames.append({
            "step": sim.step, "time_s": sim.time,
            "pos_m": sim.pos.astype(np.float32), "vel_m_s": sim.vel.astype(np.float32),
            "rot_rad": sim.rot.astype(np.float32), "spin_rad_s": sim.omg.astype(np.float32),
            "contact_state": sim.contact_state_model_order(), "contact_fn_N": fn,
        })

    def arrays(self) -> dict[str, np.ndarray]:
        """The frames stacked as written to ``snapshots.npz``."""
        if not self.frames:
            raise ValueError("no snapshot recorded; the run made no record")
        out = {key: np.stack([f[key] for f in self.frames]) for key in self.frames[0]}
        out["step"] = out["step"].astype(np.int64)
        out["time_s"] = out["time_s"].astype(np.float64)
        out["snapshot_version"] = np.array(SNAPSHOT_VERSION)
        return out

    def on_finish(self, out_dir) -> None:
        if out_dir is None or not self.frames:
            return
        with atomic_path(Path(out_dir) / SNAPSHOT_FILE) as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **self.arrays())


def read_snapshots(path) -> dict[str, np.ndarray]:
    """Read ``snapshots.npz``; a missing key or other version is a one-line error."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no snapshots; run `egbm simulate` with "
                                "--snapshot-every N to record them")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    version = int(arrays.get("snapshot_version", -1))
    if version != SNAPSHOT_VERSION:
        raise ValueError(f"{path}: snapshot_version {version}; expected {SNAPSHOT_VERSION}")
    for key in ("step", "time_s", "pos_m", "vel_m_s", "rot_rad", "spin_rad_s",
                "contact_state", "contact_fn_N"):
        if key not in arrays:
            raise ValueError(f"{path}: missing `{key}`; expected a snapshots file "
                             "(docs/run-format.md)")
    return arrays


class ProgressBar:
    """A tqdm bar over the step budget with the load and the break count, on stderr."""

    def __init__(self, max_steps: int, *, label: str = "simulate"):
        from tqdm import tqdm

        self._bar = tqdm(total=int(max_steps), desc=label, unit="step", unit_scale=True,
                         dynamic_ncols=True, file=sys.stderr)
        self._last = 0

    def on_record(self, sim, history) -> None:
        row = history[-1]
        self._bar.update(sim.step - self._last)
        self._last = sim.step
        self._bar.set_postfix(load_N=f"{row['load_N']:.4g}", broken=row["broken"],
                              refresh=False)

    def on_finish(self, out_dir) -> None:
        self._bar.close()


def wants_progress_bar(stream=None) -> bool:
    """True when ``stream`` (default stderr) is a terminal."""
    stream = sys.stderr if stream is None else stream
    return bool(getattr(stream, "isatty", lambda: False)())
