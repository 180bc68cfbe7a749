"""Atomic writes and provenance, shared by every stage.

Every file a stage writes goes through :func:`atomic_path` (write to a temporary file in the
same folder, then rename), so an interrupted job never leaves a half-written output that a
rerun could mistake for a finished one.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from egbm import __version__


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block succeeds.

    ``suffix`` defaults to the target's own suffix so that libraries which pick a format by
    extension (matplotlib, OpenCV, numpy) behave the same.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix if suffix is None else suffix
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{suffix}", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600 files; give the result the usual permissions (umask applied).
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_path, 0o666 & ~umask)
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def write_json(path: str | os.PathLike, data: Any) -> None:
    """Write ``data`` as indented JSON, atomically; numpy scalars and arrays are converted."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, default=_json_default, allow_nan=True) + "\n")


def read_json(path: str | os.PathLike, what: str) -> Any:
    """A JSON file another stage wrote; a clear error naming the file and ``what`` it is."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: {what} not found")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write text atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_csv(path: str | os.PathLike, frame) -> None:
    """Write a pandas DataFrame as CSV atomically (no index)."""
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False)


def save_figure(path: str | os.PathLike, fig, **kwargs) -> None:
    """Save a matplotlib figure atomically and close it."""
    import matplotlib.pyplot as plt

    kwargs.setdefault("dpi", 150)
    kwargs.setdefault("bbox_inches", "tight")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **kwargs)
    plt.close(fig)


def git_commit(repo: str | os.PathLike | None = None) -> str:
    """The current git commit of the checkout (``"unknown"`` outside git)."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo or Path(__file__).parent,
                             capture_output=True, text=True, timeout=10, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def config_hash(config: Any) -> str:
    """A stable SHA-256 of a JSON-serialisable config."""
    blob = json.dumps(config, sort_keys=True, default=_json_default).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


#: environment variables that change which numerical kernels numpy, OpenBLAS or numba use
NUMERICS_ENVIRONMENT = ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES", "NPY_ENABLE_CPU_FEATURES",
                        "NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES")
#: numpy SIMD extensions worth naming (its float kernels differ between them in the last bits)
_SIMD_NAMED = ("FMA3", "AVX2", "AVX512F", "AVX512_SKX", "AVX512_ICL", "AVX512_SPR")


def machine() -> dict:
    """What a result's last bits depend on besides the code, the config and the seeds.

    The DEM kernels are compiled by numba for the host processor (with multiply-add
    contraction), and numpy and OpenBLAS choose their kernels by its instruction set, so the
    same config gives the same bits on one kind of processor, not on every kind: rounding-level
    differences grow along a crack path (docs/decisions/dem.md, "Reproducibility").
    """
    env = tuple((key, os.environ[key]) for key in NUMERICS_ENVIRONMENT if key in os.environ)
    return dict(_machine("numba" in sys.modules, env))


@functools.lru_cache(maxsize=4)
def _machine(with_numba: bool, env: tuple) -> dict:
    info: dict[str, Any] = {"platform": platform.machine(), "cpu": _cpu_model()}
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:  # numpy < 2
        features = {}
    info["numpy_simd"] = [name for name in _SIMD_NAMED if features.get(name)]
    binding = sys.modules.get("llvmlite.binding") if with_numba else None
    if binding is not None:  # the target numba compiles for (read only where numba is loaded)
        info["numba_target"] = binding.get_host_cpu_name()
    if env:
        info["environment"] = dict(env)
    return info


def _cpu_model() -> str:
    """The processor's name with its family/model/stepping numbers (a virtual machine often
    names only the maker's line, "AMD EPYC")."""
    fields: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                key, _, value = line.partition(":")
                key = key.strip()
                if key in ("model name", "cpu family", "model", "stepping"):
                    fields.setdefault(key, value.strip())
                elif not key and fields:
                    break  # the first processor's block is enough
    except OSError:
        pass
    name = fields.get("model name") or platform.processor() or "unknown"
    numbers = "/".join(fields[k] for k in ("cpu family", "model", "stepping") if k in fields)
    return f"{name} (family/model/stepping {numbers})" if numbers else name


def provenance(config: Any = None, *, seed: int | None = None, **extra: Any) -> dict:
    """The provenance block stored beside every result: config hash, seed, version, commit and
    the machine (:func:`machine`)."""
    prov = {"egbm_version": __version__, "git_commit": git_commit(), "machine": machine()}
    if config is not None:
        prov["config_hash"] = config_hash(config)
    if seed is not None:
        prov["seed"] = int(seed)
    prov.update(extra)
    return prov


def write_provenance(directory: str | os.PathLike, config: Any = None, *, seed: int | None = None,
                     **extra: Any) -> Path:
    """Write ``provenance.json`` (resolved config included) into a result directory."""
    path = Path(directory) / "provenance.json"
    block = provenance(config, seed=seed, **extra)
    if config is not None:
        block["config"] = config
    write_json(path, block)
    return path


def _file_record(path: Path) -> dict:
    """Path, size and (up to 256 MB) SHA-256 of an input file."""
    rec = {"path": str(path), "bytes": path.stat().st_size}
    if rec["bytes"] <= 256 * 2**20:
        digest = hashlib.sha256()
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(2**20), b""):
                digest.update(block)
        rec["sha256"] = digest.hexdigest()
    return rec


def yaml_safe_loader():
    """PyYAML's safe loader class: libyaml's where PyYAML was built with it (about 10x faster
    on the config schema, which every workflow job reads), else the pure-Python one."""
    import yaml

    return getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def yaml_safe_load(text: str):
    """``yaml.safe_load`` with :func:`yaml_safe_loader`."""
    import yaml

    return yaml.load(text, Loader=yaml_safe_loader())


def record_provenance(output: str | os.PathLike, *, command: list[str],
                      inputs: list[str | os.PathLike] = (), config_path: str | os.PathLike | None = None,
                      seed: int | None = None) -> Path:
    """Record how ``output`` was made in ``provenance.json`` beside it (in the output itself
    when it is a directory), written by the stage that made it.

    The file holds the version, commit and (with ``config_path``) the resolved config and
    its hash of the last writer, and per output name its command line, input files (path,
    size, SHA-256), seed and time. Several jobs writing into one directory merge their
    entries under a lock; the file is replaced atomically, so a killed job leaves the old one.
    """
    import fcntl
    import time

    output = Path(output)
    directory = output if output.is_dir() else output.parent
    name = "." if output.is_dir() else output.name
    entry = {"command": [str(a) for a in command],
             "inputs": [_file_record(Path(p)) for p in inputs if Path(p).is_file()],
             "input_dirs": [str(p) for p in inputs if Path(p).is_dir()],
             "written_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    if seed is not None:
        entry["seed"] = int(seed)
    config = None
    if config_path is not None and Path(config_path).is_file():
        config = yaml_safe_load(Path(config_path).read_text()) or {}
        entry["config"] = str(config_path)
    path = directory / "provenance.json"
    directory.mkdir(parents=True, exist_ok=True)
    lock = os.open(directory, os.O_RDONLY)  # a lock on the directory itself: no extra file
    try:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            current = json.loads(path.read_text()) if path.exists() else {}
        except (OSError, ValueError):
            current = {}  # a corrupt record is rewritten, not trusted
        block = provenance(config)
        if config is not None:
            block["config"] = config
        current.update(block)
        current.setdefault("outputs", {})[name] = entry
        write_json(path, current)
    finally:
        os.close(lock)  # releases the lock
    return path
