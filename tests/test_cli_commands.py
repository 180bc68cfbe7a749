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
