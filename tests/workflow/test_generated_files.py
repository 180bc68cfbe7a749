"""config/README.md and workflow/envs/egbm.yaml are current with the schemas and the lock."""

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "generate_workflow_files.py"


def _generator():
    spec = importlib.util.spec_from_file_location("generate_workflow_files", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_generated_files_are_current():
    done = subprocess.run([sys.executable, str(SCRIPT), "--check"], capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr


def test_config_readme_lists_every_key_of_the_config():
    def dotted(node, prefix=""):
        for key, value in node.items():
            yield prefix + key
            if isinstance(value, dict):
                yield from dotted(value, f"{prefix}{key}.")

    text = (ROOT / "config" / "README.md").read_text()
    listed = re.findall(r"^\| `([^`]+)`", text, re.M)
    patterns = [re.compile(re.escape(k).replace(re.escape("<name>"), r"[^.]+") + "$")
                for k in listed]
    config = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    missing = sorted(k for k in dotted(config) if not any(p.match(k) for p in patterns))
    assert not missing, f"config keys missing from config/README.md: {missing}"


def test_conda_env_pins_what_the_lock_pins():
    env = yaml.safe_load((ROOT / "workflow" / "envs" / "egbm.yaml").read_text())
    pip = next(d["pip"] for d in env["dependencies"] if isinstance(d, dict))
    lock = re.findall(r"^([A-Za-z0-9_.-]+==\S+?)\s", (ROOT / "environment.lock").read_text(),
                      re.M)
    assert sorted(p for p in pip if "==" in p) == sorted(lock)
    assert "python=3.11" in env["dependencies"]


def test_comment_parser_follows_indentation():
    comments = _generator().config_comments(
        "a:\n  b: 1   # first\n  c:\n    d: x # second\ne: 2 # third\n")
    assert comments == {"a.b": "first", "a.c.d": "second", "e": "third"}
