"""`egbm build ...` end to end on a small packing and a synthetic photo."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
from specimen_helpers import PIXEL, stats_dict, synthetic_photo

from egbm.cli import main
from egbm.dem.model_file import load_model

CONFIG = Path(__file__).resolve().parents[2] / "config" / "config.yaml"


def test_cli_builds_packing_models_variants_and_figures(tmp_path, capsys):
    grains, segs = synthetic_photo()
    np.savez(tmp_path / "grains.npz", grains=grains["grains"], labels=grains["labels"], pixel_size_m=PIXEL)
    pd.DataFrame(segs, columns=["x1", "y1", "x2", "y2"]).to_csv(tmp_path / "boundaries.csv", index=False)
    (tmp_path / "stats.json").write_text(json.dumps(stats_dict()))
    sizes = {"minerals": {n: {"equivalent_diameter": {"lognormal": {"mu": float(np.log(3e-3)), "sigma": 0.3}}}
                          for n in ("quartz", "kfeldspar", "plagioclase", "biotite")}}
    (tmp_path / "summary.json").write_text(json.dumps(sizes))
    t = str(tmp_path)
    assert main(["build", "packing", "--out", f"{t}/pk.npz", "--config", str(CONFIG), "--r-min-mm", "0.45",
                 "--notch-width-mm", "2.0", "--seed", "5"]) == 0
    assert main(["build", "egbm", "--packing", f"{t}/pk.npz", "--out", f"{t}/e.npz", "--config", str(CONFIG),
                 "--stats", f"{t}/stats.json", "--grains", f"{t}/grains.npz", "--boundaries",
                 f"{t}/boundaries.csv", "--centre-mm", "35", "40", "--rotation-deg", "10", "--specimen", "EGBM-T",
                 "--report", f"{t}/e.json", "--figure", f"{t}/e.png"]) == 0
    assert main(["build", "vgbm", "--packing", f"{t}/pk.npz", "--out", f"{t}/v.npz", "--config", str(CONFIG),
                 "--stats", f"{t}/stats.json", "--composition", "VGBM-3", "--grain-sizes", f"{t}/summary.json",
                 "--report", f"{t}/v.json"]) == 0
    assert main(["build", "variant", "--model", f"{t}/e.npz", "--out", f"{t}/off.npz", "--dfn-off"]) == 0
    assert main(["build", "figure13", "--egbm", f"{t}/e.npz", "--vgbm", f"{t}/v.npz", "--out", f"{t}/f13.png"]) == 0
    e = load_model(tmp_path / "e.npz")
    assert e.meta["specimen"] == "EGBM-T" and e.meta["geometry"]["span_m"] == 0.03
    assert e.meta["dfn"]["alpha_m"] == 0.8  # config dfn.weakening_factor
    v = json.loads((tmp_path / "v.json").read_text())
    for k, target in {"quartz": 59.02, "kfeldspar": 27.91, "plagioclase": 6.12, "biotite": 6.95}.items():
        assert abs(v["voronoi"]["achieved_pct"][k] - target) <= 0.5
    assert not load_model(tmp_path / "off.npz").dfn_weakened.any()
    for png in ("e.png", "f13.png"):
        assert (tmp_path / png).stat().st_size > 10_000
    # bad input: a clear error, exit 2, and nothing written
    capsys.readouterr()
    rc = main(["build", "egbm", "--packing", f"{t}/pk.npz", "--out", f"{t}/bad.npz", "--config", str(CONFIG),
               "--stats", f"{t}/stats.json", "--grains", f"{t}/grains.npz", "--boundaries", f"{t}/boundaries.csv",
               "--centre-mm", "5", "40"])
    assert rc == 2 and "leaves the photo" in capsys.readouterr().err
    assert not (tmp_path / "bad.npz").exists()
    rc = main(["build", "vgbm", "--packing", f"{t}/pk.npz", "--out", f"{t}/bad.npz", "--config", str(CONFIG),
               "--no-dfn", "--composition", "VGBM-9", "--grain-sizes", f"{t}/summary.json"])
    assert rc == 2 and "VGBM-9" in capsys.readouterr().err
