"""The seaborn-themed statistical figures: EGBM against VGBM and the fidelity Pareto figure."""

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from matplotlib.image import imread

from egbm.experiments.fidelity import pareto_figure
from egbm.plots.figures import fig_group_comparison
from egbm.plots.theme import RC, use_theme


def test_theme_sets_the_project_sizes_on_seaborn_ticks():
    plt.rcParams.update({"font.size": 20, "axes.spines.top": True})
    use_theme()
    assert plt.rcParams["font.size"] == RC["font.size"]
    assert plt.rcParams["axes.spines.top"] is False
    assert plt.rcParams["xtick.major.size"] > 0  # 'ticks' style draws tick marks


def test_group_comparison_draws_every_specimen(tmp_path):
    runs = pd.DataFrame({"specimen": [f"S{k}" for k in range(7)],
                         "kind": ["image"] * 4 + ["voronoi"] * 3,
                         "k_ic_Pa_sqrt_m": [1.1e6, 1.2e6, 0.9e6, 1.0e6, 0.7e6, 0.8e6, 0.75e6]})
    stats = pd.DataFrame([{
        "metric": "k_ic_Pa_sqrt_m", "group_first": "image", "group_second": "voronoi",
        "n_first": 4, "n_second": 3, "mean_first": 1.05e6, "mean_second": 0.75e6,
        "ci_low_first": 0.95e6, "ci_high_first": 1.15e6, "ci_low_second": 0.7e6,
        "ci_high_second": 0.8e6, "mannwhitney_u": 12, "p_value": 0.03, "confidence": 0.95}])
    runs.to_csv(tmp_path / "runs.csv", index=False)
    stats.to_csv(tmp_path / "stats.csv", index=False)
    out = tmp_path / "groups.png"
    fig_group_comparison(tmp_path / "runs.csv", tmp_path / "stats.csv", out)
    img = imread(out)
    assert img.shape[0] > 200 and img[..., :3].std() > 0.05


@pytest.mark.parametrize("specimens", [("A", "B"), ("A", "B", "C", "D")])
def test_pareto_figure_draws_each_specimen(tmp_path, specimens):
    # two panels: the legend beside them; four: the legend in the empty sixth panel
    rows = []
    for specimen in specimens:
        for k, (knob, value) in enumerate([("r_min", 0.18), ("r_min", 0.36), ("rate", 0.01)]):
            rows.append({"specimen": specimen, "knob": knob, "value": value, "run_id": f"{k}",
                         "is_reference": k == 0, "particle_steps": 10.0 ** (9 - k),
                         "abs_k_ic_rel_err": 0.0 if k == 0 else 0.05 * k, "wall_s": 10.0 - k})
    out = tmp_path / "pareto.png"
    pareto_figure(pd.DataFrame(rows), out)
    img = imread(out)
    assert img.shape[1] > 600 and np.asarray(img)[..., :3].std() > 0.05


def test_the_kept_theme_is_what_seaborn_sets_and_needs_no_seaborn_import():
    # theme_seaborn.json must be seaborn's own settings for the installed version (rewrite it
    # with egbm.plots.theme.write_seaborn_theme after an upgrade), and applying it must leave
    # matplotlib exactly as seaborn.set_theme does, without importing seaborn
    import json
    import subprocess
    import sys

    from egbm.plots.theme import THEME_FILE, seaborn_theme

    kept = json.loads(THEME_FILE.read_text())
    assert kept == json.loads(json.dumps(seaborn_theme()))
    code = (
        "import sys, json, matplotlib; matplotlib.use('Agg'); from egbm.plots import theme\n"
        "if sys.argv[1] == 'seaborn':\n"
        "    import seaborn as sns\n"
        "    sns.set_theme(context='paper', style='ticks', palette='colorblind', rc=theme.RC)\n"
        "else:\n"
        "    theme.use_theme()\n"
        "import matplotlib.colors as mc\n"
        "cmap = matplotlib.colormaps[matplotlib.rcParams['image.cmap']]\n"
        "print(json.dumps([{k: repr(v) for k, v in matplotlib.rcParams.items()},\n"
        "                  {c: repr(mc.to_rgba(c)) for c in 'bgrmyck'},\n"
        "                  repr(cmap(range(cmap.N)).tolist()), 'seaborn' in sys.modules]))\n")
    out = {}
    for mode in ("seaborn", "kept"):
        run = subprocess.run([sys.executable, "-c", code, mode], capture_output=True, text=True,
                             check=True)
        out[mode] = json.loads(run.stdout)
    rc_s, codes_s, cmap_s, _ = out["seaborn"]
    rc_k, codes_k, cmap_k, imported = out["kept"]
    assert {k for k in rc_s if rc_s[k] != rc_k.get(k)} == set()
    assert codes_s == codes_k and cmap_s == cmap_k
    assert imported is False
