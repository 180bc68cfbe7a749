"""Every egbm command records its output's provenance beside it (egbm.io.record_provenance)."""

from __future__ import annotations

import hashlib
import json
from concurrent.futures import ThreadPoolExecutor

from egbm.cli import main
from egbm.io import record_provenance


def test_entries_of_one_directory_merge_and_name_their_inputs(tmp_path):
    source = tmp_path / "in.txt"
    source.write_text("input")
    out = tmp_path / "results"
    out.mkdir()
    outputs = [out / f"table{k}.csv" for k in range(8)]
    for path in outputs:
        path.write_text("x")
    with ThreadPoolExecutor(4) as pool:  # jobs writing into one folder at once lose nothing
        list(pool.map(lambda p: record_provenance(p, command=["egbm", "t", p.name],
                                                  inputs=[source], seed=3), outputs))
    prov = json.loads((out / "provenance.json").read_text())
    assert sorted(prov["outputs"]) == sorted(p.name for p in outputs)
    entry = prov["outputs"]["table3.csv"]
    assert entry["command"] == ["egbm", "t", "table3.csv"] and entry["seed"] == 3
    assert entry["inputs"][0]["sha256"] == hashlib.sha256(b"input").hexdigest()
    assert {"egbm_version", "git_commit"} <= set(prov)


def test_a_command_records_its_output_and_config(tmp_path, monkeypatch):
    config = tmp_path / "resolved.yaml"
    config.write_text("seeds: {packing: 7}\n")
    monkeypatch.setenv("EGBM_CONFIG", str(config))
    out = tmp_path / "photo.png"
    assert main(["synth", "photo", "--specimen", "1", "--seed", "5", "--out", str(out)]) == 0
    prov = json.loads((tmp_path / "provenance.json").read_text())
    entry = prov["outputs"]["photo.png"]
    assert entry["command"][:3] == ["egbm", "synth", "photo"] and entry["seed"] == 5
    assert prov["config"] == {"seeds": {"packing": 7}} and entry["config"] == str(config)


def test_a_failed_command_records_nothing(tmp_path):
    assert main(["build", "variant", "--model", str(tmp_path / "missing.npz"), "--dfn-off",
                 "--out", str(tmp_path / "v.npz")]) == 2
    assert not (tmp_path / "provenance.json").exists()


def test_provenance_names_the_machine_and_its_numerics_settings(monkeypatch):
    from egbm.io import provenance

    monkeypatch.delenv("NUMBA_CPU_NAME", raising=False)
    monkeypatch.setenv("OPENBLAS_CORETYPE", "Haswell")
    block = provenance()["machine"]
    assert block["cpu"] and block["platform"]
    assert isinstance(block["numpy_simd"], list)
    assert block["environment"]["OPENBLAS_CORETYPE"] == "Haswell"
    assert "NUMBA_CPU_NAME" not in block["environment"]
    monkeypatch.setenv("NUMBA_CPU_NAME", "generic")
    assert provenance()["machine"]["environment"]["NUMBA_CPU_NAME"] == "generic"
