"""Interrupted jobs: a killed DEM run resumes from its checkpoint and ends bit-identical to an
uninterrupted run; a killed image or build job leaves nothing a rerun takes for finished.

The DEM runs are `egbm simulate` subprocesses (single thread) on a 100-particle SCB model; the
kill comes once the first checkpoint is on disk. The image/build jobs are killed by SIGKILL
from inside, at a chosen point of their output writing (deterministic, unlike a timed kill).
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest
from reliability_helpers import ENV, ROOT, egbm, egbm_command, vgbm_model

#: summary.json entries that measure the machine, not the run (excluded from the comparison)
WALL_CLOCK_KEYS = ("wall_s", "particle_steps_per_s", "timing")  # timing: per-phase wall times
RUN_FILES = ("history.csv", "cracks.csv", "circles.csv", "circles.json")
STEPS = 10_000  # the peak comes at about step 5,600 and the five cracks at 5,700-7,400: all after the kill
CHECKPOINT_EVERY = 2_000


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    from egbm.dem.model_file import write_model

    path = tmp_path_factory.mktemp("model") / "tiny.npz"
    write_model(path, vgbm_model())
    return path


def _simulate_args(model, out, ck):
    # the stop rule is disarmed (min-cracks, max-disp) so that every run ends at --max-steps
    return ["simulate", str(model), "--experiment", "scb", "--out", str(out),
            "--rate-m-s", "0.05", "--roller-radius-mm", "1.0", "--record-every", "100",
            "--checkpoint-every", str(CHECKPOINT_EVERY), "--checkpoint-dir", str(ck),
            "--max-steps", str(STEPS), "--min-cracks", "100000", "--max-disp-mm", "10"]


@pytest.fixture(scope="module")
def reference_run(model_file, tmp_path_factory):
    """The same command uninterrupted (in-process, single thread)."""
    folder = tmp_path_factory.mktemp("reference")
    code, _, err = egbm(_simulate_args(model_file, folder / "run", folder / "ck"))
    assert code == 0, err
    return folder / "run"


def _summary(run):
    doc = json.loads((run / "summary.json").read_text())
    for key in WALL_CLOCK_KEYS:
        doc.pop(key)
    return doc


def _assert_same_run(run, reference):
    for name in RUN_FILES:
        assert (run / name).read_bytes() == (reference / name).read_bytes(), name
    assert _summary(run) == _summary(reference)
    with np.load(run / "final_state.npz") as a, np.load(reference / "final_state.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for key in a.files:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_killed_run_resumes_from_its_checkpoint_and_ends_identical(model_file, reference_run,
                                                                   tmp_path, sig):
    out, ck = tmp_path / "run", tmp_path / "ck"
    cmd = egbm_command() + _simulate_args(model_file, out, ck)
    proc = subprocess.Popen(cmd, env=ENV, cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 120
    while not (ck / "checkpoint.npz").exists():
        assert proc.poll() is None, f"run ended before a checkpoint: {proc.communicate()[0]}"
        assert time.monotonic() < deadline, "no checkpoint within 120 s"
        time.sleep(0.01)
    proc.send_signal(sig)
    proc.communicate(timeout=60)
    assert proc.returncode == -sig, "the run finished before the kill; make it longer"
    assert not (out / "summary.json").exists()  # nothing that looks finished
    with np.load(ck / "checkpoint.npz") as npz:
        killed_at = int(npz["step_int"])
    assert 0 < killed_at < STEPS and killed_at % CHECKPOINT_EVERY == 0
    crack_steps = np.loadtxt(reference_run / "cracks.csv", delimiter=",", skiprows=1, usecols=0, ndmin=1)
    assert (crack_steps > killed_at).any(), "the resumed part must hold bond breaks"

    rerun = subprocess.run(cmd, env=ENV, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert f"resumed from {ck / 'checkpoint.npz'} at step {killed_at}" in rerun.stderr
    assert not (ck / "checkpoint.npz").exists()  # removed once the run files are written
    _assert_same_run(out, reference_run)


def _killed_at(code: str, argv: list[str]) -> subprocess.CompletedProcess:
    """Run ``egbm ARGV`` in a subprocess after ``code`` installed a self-SIGKILL trap."""
    script = (f"import os, signal, sys\n{code}\n"
              "from egbm.cli import main\nsys.exit(main(sys.argv[1:]))\n")
    return subprocess.run([sys.executable, "-c", script, *argv], env=ENV, cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def _visible(folder):
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith(".")) \
        if folder.exists() else []


def test_packing_killed_while_writing_leaves_no_packing(tmp_path):
    out = tmp_path / "pk.npz"
    argv = ["build", "packing", "--out", str(out), "--r-min-mm", "0.5", "--size-ratio", "2",
            "--diameter-mm", "25", "--notch-length-mm", "6.25", "--notch-width-mm", "1.5",
            "--seed", "3"]
    trap = ("import numpy as np\n"
            "def killed(fh, **arrays):\n"
            "    fh.write(b'PK\\x03\\x04 half an archive')\n"
            "    fh.flush()\n"
            "    os.kill(os.getpid(), signal.SIGKILL)\n"
            "np.savez_compressed = killed\n")
    proc = _killed_at(trap, argv)
    assert proc.returncode == -signal.SIGKILL
    assert not out.exists() and _visible(tmp_path) == []
    code, _, err = egbm(argv)
    assert code == 0, err
    from egbm.specimen import load_packing

    assert load_packing(out).n_particles > 50


@pytest.fixture(scope="module")
def photo(tmp_path_factory):
    from test_reliability_bad_inputs import _photo_rgb

    path = tmp_path_factory.mktemp("photo") / "photo.png"
    cv2.imwrite(str(path), _photo_rgb()[:, :, ::-1])
    return path


def _segment_argv(photo, out):
    return ["segment", str(photo), "--pixel-size-mm", "0.1", "--thresholds", "28,55,10.5",
            "--median-radius-px", "1", "--min-speck-px", "4", "--no-figures", "--out", str(out)]


@pytest.mark.parametrize("where", ["staging", "renaming"])
def test_segment_killed_while_writing_leaves_no_finished_output(photo, tmp_path, where):
    from egbm.imaging.pipeline import OUTPUT_FILES

    out = tmp_path / "out"
    if where == "staging":  # killed while the outputs are written into the staging folder
        trap = ("import pandas as pd\n"
                "def killed(*a, **k):\n"
                "    os.kill(os.getpid(), signal.SIGKILL)\n"
                "pd.DataFrame.to_csv = killed\n")
    else:  # killed after two of the outputs were renamed into place
        trap = ("import egbm.imaging.pipeline as pl\n"
                "real, calls = os.replace, []\n"
                "def replace(a, b):\n"
                "    if str(b).startswith(sys.argv[-1]) and '.segment-staging' not in str(b):\n"
                "        calls.append(b)\n"
                "        if len(calls) == 3:\n"
                "            os.kill(os.getpid(), signal.SIGKILL)\n"
                "    real(a, b)\n"
                "pl.os.replace = replace\n")
    proc = _killed_at(trap, _segment_argv(photo, out))
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    left = _visible(out)
    assert "summary.json" not in left  # the completion marker, renamed last
    if where == "staging":
        assert left == []
    code, _, err = egbm(_segment_argv(photo, out))
    assert code == 0, err
    assert _visible(out) == sorted([*OUTPUT_FILES, "provenance.json"])  # and its record
    assert json.loads((out / "summary.json").read_text())["grain_counts"]["all"] > 0
