import math

import numpy as np
import pandas as pd
import pytest

from egbm.analysis.cracks import (
    classify_cracks,
    crack_counts,
    crack_path_distance,
    first_crack,
    main_crack,
    quasi_static_check,
)
from egbm.analysis.runio import ModelInfo, read_cracks, read_history


def tiny_model():
    # four particles in a row: 0-1 a quartz parallel bond (weakened), 1-2 a quartz/K-feldspar
    # smooth joint, 2-3 an unbonded contact
    return ModelInfo(
        path=None,
        meta={},
        thickness=1.0,
        particle_pos=np.array([[0.0, 0.0], [1e-3, 0.0], [2e-3, 0.0], [3e-3, 0.0]]),
        particle_radius=np.full(4, 0.5e-3),
        particle_mineral=np.array([1, 1, 2, 2], dtype=np.int8),
        contact_i=np.array([0, 1, 2]),
        contact_j=np.array([1, 2, 3]),
        contact_model=np.array([1, 2, 0], dtype=np.int8),
        dfn_weakened=np.array([True, False, False]),
    )


def crack_row(i, j, kind, mode, mi, mj, step=10, load=1.0, weakened=False, x=0.0, y=0.0):
    return {
        "step": step,
        "time_s": 0.0,
        "x_m": x,
        "y_m": y,
        "nx": 1.0,
        "ny": 0.0,
        "size_m": 1e-3,
        "kind": kind,
        "mode": mode,
        "particle_i": i,
        "particle_j": j,
        "mineral_i": mi,
        "mineral_j": mj,
        "grain_i": 0,
        "grain_j": 1,
        "dfn_weakened": weakened,
        "load_N": load,
    }


def test_known_breaks_are_classified_from_row_and_model_contact():
    cracks = pd.DataFrame(
        [
            crack_row(0, 1, "intragranular", "tensile", 1, 1),
            crack_row(2, 1, "intergranular", "shear", 2, 1),
        ]
    )  # pair given j, i
    out = classify_cracks(cracks, tiny_model())
    assert out["crack_type"].tolist() == ["intra_tensile", "inter_shear"]
    assert out["mineral"].tolist() == ["quartz", "kfeldspar-quartz"]
    assert out["contact"].tolist() == [0, 1]
    assert out["model_weakened"].tolist() == [True, False]


def test_kind_disagreeing_with_model_contact_is_an_error():
    cracks = pd.DataFrame([crack_row(1, 2, "intragranular", "tensile", 1, 2)])
    with pytest.raises(ValueError, match="disagrees with model contact 1"):
        classify_cracks(cracks, tiny_model())


def test_unbonded_or_unknown_pairs_cannot_break():
    with pytest.raises(ValueError, match="unbonded"):
        classify_cracks(
            pd.DataFrame([crack_row(2, 3, "intergranular", "shear", 2, 2)]), tiny_model()
        )
    with pytest.raises(ValueError, match=r"\(0, 3\) is not a contact"):
        classify_cracks(
            pd.DataFrame([crack_row(0, 3, "intergranular", "shear", 1, 2)]), tiny_model()
        )


def test_counts_and_shares_by_type_and_mineral():
    rows = (
        [crack_row(0, 1, "intragranular", "tensile", 1, 1)] * 6
        + [crack_row(0, 1, "intragranular", "shear", 3, 3)]
        + [crack_row(1, 2, "intergranular", "tensile", 1, 2)] * 2
        + [crack_row(1, 2, "intergranular", "shear", 4, 1)]
    )
    counts = crack_counts(classify_cracks(pd.DataFrame(rows)))
    assert (
        counts["n_intra_tensile"],
        counts["n_intra_shear"],
        counts["n_inter_tensile"],
        counts["n_inter_shear"],
    ) == (6, 1, 2, 1)
    assert counts["inter_share"] == pytest.approx(0.3)
    assert counts["by_mineral"] == {
        "quartz": {"intra_tensile": 6},
        "plagioclase": {"intra_shear": 1},
        "kfeldspar-quartz": {"inter_tensile": 2},
        "biotite-quartz": {"inter_shear": 1},
    }


def ramp_history(peak=1000.0, n=100, peak_step=60):
    steps = np.arange(n + 1)
    load = np.where(
        steps <= peak_step, peak * steps / peak_step, peak * (1 - (steps - peak_step) / n)
    )
    return pd.DataFrame(
        {
            "step": steps,
            "disp_m": steps * 1e-6,
            "load_N": load,
            "support_left_N": load / 2,
            "support_right_N": load / 2,
        }
    )


def test_crack_initiation_threshold_ignores_relaxation_breaks():
    history = ramp_history()
    tip = (0.0, 5e-3)
    cracks = pd.DataFrame(
        [
            crack_row(
                0, 1, "intragranular", "tensile", 1, 1, step=0, load=0.0, x=9e-3
            ),  # relaxation: breaks before the roller loads the specimen
            crack_row(1, 2, "intergranular", "shear", 1, 2, step=27, load=450.0, x=1e-3, y=6e-3),
            crack_row(0, 1, "intragranular", "tensile", 1, 1, step=40, load=666.7, x=0.0, y=6e-3),
        ]
    )
    res = first_crack(classify_cracks(cracks), history, notch_tip=tip)
    assert res["crack_initiation_threshold"] == pytest.approx(0.45)
    assert res["first_crack_type"] == "inter_shear"
    assert res["n_ignored_low_load"] == 1
    assert res["first_crack_distance_m"] == pytest.approx(math.sqrt(2) * 1e-3)
    assert res["first_crack_angle_deg"] == pytest.approx(45.0)
    raw = first_crack(cracks, history, min_load_fraction=0.0, notch_tip=tip)
    assert raw["crack_initiation_threshold"] < 1e-4


def test_crack_load_falls_back_to_history_interpolation():
    cracks = pd.DataFrame([crack_row(0, 1, "intragranular", "tensile", 1, 1, step=30, load=np.nan)])
    res = first_crack(cracks, ramp_history())
    assert res["first_crack_load_N"] == pytest.approx(500.0)
    assert res["crack_initiation_threshold"] == pytest.approx(0.5)


def test_threshold_uses_the_history_load_not_the_noisy_step_load():
    # A per-step reaction above the record-averaged peak must not give CIT > 1.
    cracks = pd.DataFrame([crack_row(0, 1, "intragranular", "tensile", 1, 1, step=60, load=1019.0)])
    res = first_crack(cracks, ramp_history())
    assert res["crack_initiation_threshold"] == pytest.approx(1.0)
    assert res["first_crack_load_N"] == pytest.approx(1000.0)


def test_no_crack_gives_nan_threshold():
    empty = pd.DataFrame(columns=["step", "x_m", "y_m", "kind", "mode", "load_N"])
    res = first_crack(empty, ramp_history())
    assert not res["first_crack_found"] and math.isnan(res["crack_initiation_threshold"])


def test_quasi_static_check_at_peak():
    history = ramp_history()
    history.loc[60, ["support_left_N", "support_right_N"]] = [485.0, 485.0]  # 3 % short at the peak
    history.loc[10, "support_left_N"] = 0.0  # far from the peak: must not matter
    res = quasi_static_check(history)
    assert res["step"] == 60
    assert res["rel_diff"] == pytest.approx(0.03)
    assert res["passed"] is False
    assert quasi_static_check(history, tolerance=0.05)["passed"] is True
    assert quasi_static_check(history.drop(columns=["support_left_N"]))["passed"] is None


def chain(xs, ys, size=0.2e-3):
    return pd.DataFrame({"x_m": xs, "y_m": ys, "size_m": size})


def test_main_crack_of_a_straight_chain_has_unit_tortuosity():
    a = 5e-3
    ys = a + 0.2e-3 * np.arange(1, 21)
    straight = chain(np.zeros(20), ys)
    far = chain(
        8e-3 + 0.1e-3 * np.arange(40) % 1e-3, 1e-3 + 0.1e-3 * (np.arange(40) // 10)
    )  # bigger, away
    res = main_crack(pd.concat([straight, far], ignore_index=True), notch_tip=(0.0, a))
    assert res["touches_notch"]
    assert res["n_cracks"] == 20
    assert sorted(res["members"]) == list(range(20))
    assert res["length_m"] == pytest.approx(20 * 0.2e-3)
    assert res["tortuosity"] == pytest.approx(1.0)


def test_main_crack_of_a_zigzag_has_known_tortuosity():
    a, dy, h, n = 5e-3, 0.2e-3, 0.1e-3, 15
    k = np.arange(1, n + 1)
    xs = np.where(k % 2, h, -h)
    res = main_crack(chain(xs, a + dy * k), notch_tip=(0.0, a), link_distance=0.3e-3)
    length = math.hypot(h, dy) + (n - 1) * math.hypot(2 * h, dy)
    assert res["length_m"] == pytest.approx(length)
    assert res["tortuosity"] == pytest.approx(length / math.hypot(xs[-1], n * dy))


def test_main_crack_away_from_notch_is_flagged():
    res = main_crack(chain(np.full(5, 8e-3), 1e-3 + 0.2e-3 * np.arange(5)), notch_tip=(0.0, 5e-3))
    assert res["touches_notch"] is False and res["n_cracks"] == 5


def test_crack_path_distance():
    line = np.array([[0.0, 0.0], [0.0, 4e-3]])
    shifted = line + [1e-3, 0.0]
    d = crack_path_distance(line, shifted)
    assert d["mean_distance_m"] == pytest.approx(1e-3)
    assert d["hausdorff_m"] == pytest.approx(1e-3)
    assert crack_path_distance(line, line)["hausdorff_m"] == 0.0
    half = np.array([[0.0, 0.0], [0.0, 2e-3]])
    assert crack_path_distance(line, half)["hausdorff_m"] == pytest.approx(2e-3, rel=1e-6)


def test_readers_name_file_and_column(tmp_path):
    bad = tmp_path / "history.csv"
    bad.write_text("step,disp_m\n0,0\n")
    with pytest.raises(ValueError, match=r"history.csv: missing column\(s\) \['load_N'\]"):
        read_history(bad)
    cracks = tmp_path / "cracks.csv"
    pd.DataFrame([crack_row(0, 1, "intragranular", "bending", 1, 1)]).to_csv(cracks, index=False)
    with pytest.raises(ValueError, match="column 'mode' has \\['bending'\\]"):
        read_cracks(cracks)
