"""The subcommand table of ``egbm`` matches what each stage module registers, and a command
line imports only the stage it names."""

import argparse
import importlib
import subprocess
import sys

from egbm.cli import COMMAND_MODULES, STAGE_COMMANDS, build_parser


def test_each_stage_registers_exactly_its_commands():
    for module in STAGE_COMMANDS:
        parser = argparse.ArgumentParser()
        sub = parser.add_subparsers(dest="command")
        importlib.import_module(module).register(sub)
        assert set(sub.choices) == {c for c, m in COMMAND_MODULES.items() if m == module}, module


def test_help_lists_every_command_and_one_command_imports_one_stage():
    listed = build_parser([])._subparsers._group_actions[0].choices
    assert set(listed) == set(COMMAND_MODULES)
    one = build_parser(["--threads", "2", "simulate", "m.npz"])._subparsers._group_actions[0]
    assert set(one.choices) == {"simulate", "ucs-model", "calibrate"}
    code = ("import sys; from egbm.cli import build_parser; build_parser(['config', 'check']);"
            "print('egbm.plots.figures' in sys.modules, 'egbm.specimen.build' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_a_command_runs_with_small_pages_unless_the_environment_says_otherwise():
    # numpy's huge-page advice is off in an egbm process (the measured default), and the
    # environment's NUMPY_MADVISE_HUGEPAGE wins over it
    import os

    env = {k: v for k, v in os.environ.items() if k != "NUMPY_MADVISE_HUGEPAGE"}
    fresh = ("import egbm.cli as c; c.small_pages_by_default(); import numpy as np;"
             "f = np._core.multiarray._set_madvise_hugepage; print(f(False))")
    out = subprocess.run([sys.executable, "-c", fresh], capture_output=True, text=True,
                         check=True, env=env)
    assert out.stdout.split() == ["False"]
    out = subprocess.run([sys.executable, "-c", fresh], capture_output=True, text=True,
                         check=True, env=dict(env, NUMPY_MADVISE_HUGEPAGE="1"))
    assert out.stdout.split() == ["True"]


def test_the_thread_count_reaches_numba_with_or_without_importing_it():
    # the executable sets it through NUMBA_NUM_THREADS before numba is imported (a command
    # that runs no kernel then never imports numba); an in-process caller imports numba and
    # sets it there; either way numba ends up with min(threads, its own limit)
    import os

    env = {k: v for k, v in os.environ.items() if k != "NUMBA_NUM_THREADS"}
    probe = ("import sys; from egbm.cli import set_threads; set_threads({t}, whole_process={w});"
             "print('numba' in sys.modules); import numba; print(numba.get_num_threads())")
    cpus = len(os.sched_getaffinity(0))
    for threads, extra, expected in [(1, {}, 1), (64, {}, cpus),
                                     (64, {"NUMBA_NUM_THREADS": "1"}, 1)]:
        for whole in (True, False):
            out = subprocess.run([sys.executable, "-c", probe.format(t=threads, w=whole)],
                                 capture_output=True, text=True, check=True,
                                 env=dict(env, **extra))
            imported, count = out.stdout.split()
            assert imported == str(not whole)
            assert int(count) == expected, (threads, extra, whole)
