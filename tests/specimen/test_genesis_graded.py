"""Graded SCB packing: coarser particles away from the ligament above the notch."""

import argparse

import numpy as np
import pytest
from scipy.spatial import cKDTree

from egbm.cli import main
from egbm.specimen import load_packing, make_packing
from egbm.specimen.cli import _grading
from egbm.specimen.genesis import Grading

RADIUS = 12e-3
NOTCH_LENGTH, NOTCH_WIDTH = 6e-3, 0.8e-3
R_MIN, R_MAX = 0.2e-3, 0.4e-3
KW = dict(r_min=R_MIN, r_max=R_MAX, radius=RADIUS, notch_length=NOTCH_LENGTH, notch_width=NOTCH_WIDTH)
GRADING = Grading(fine_half_width=2.5e-3, transition=2.5e-3, coarse_factor=2.0)
FINE_END = GRADING.fine_half_width
COARSE_START = GRADING.fine_half_width + GRADING.transition
BANDS = {"fine": (0.0, FINE_END), "transition": (FINE_END, COARSE_START), "coarse": (COARSE_START, RADIUS)}
DRIFT = 1e-3  # how far a centre may move during the compaction (measured up to about 1 mm)
MARGIN = 2 * GRADING.coarse_factor * R_MAX  # a largest coarse diameter away from every carved edge


@pytest.fixture(scope="module")
def uniform():
    return make_packing(**KW, seed=7)


@pytest.fixture(scope="module")
def graded():
    return make_packing(**KW, seed=7, grading=GRADING)


def _interior(points, lo, hi):
    """Points with lo <= |x| < hi, at least MARGIN from the arc, the flat edge and the notch."""
    ax = np.abs(points[:, 0])
    return (ax >= lo) & (ax < hi) & (np.hypot(points[:, 0], points[:, 1]) < RADIUS - MARGIN) \
        & (points[:, 1] > MARGIN) & ~((ax < NOTCH_WIDTH / 2 + MARGIN) & (points[:, 1] < NOTCH_LENGTH + MARGIN))


def _grid(step):
    xs = np.arange(-RADIUS, RADIUS, step) + step / 2
    ys = np.arange(0.0, RADIUS, step) + step / 2
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack([gx.ravel(), gy.ravel()])


def test_scale_profile_and_expected_count():
    x = np.array([0.0, -2.5e-3, 2.5e-3, 3.75e-3, -5e-3, 9e-3])
    np.testing.assert_allclose(GRADING.scale(x), [1, 1, 1, 1.5, 2, 2])
    step = Grading(fine_half_width=1e-3, transition=0.0, coarse_factor=3.0)
    np.testing.assert_allclose(step.scale(np.array([0.9e-3, 1.1e-3])), [1, 3])
    assert Grading(fine_half_width=0.0, transition=0.0, coarse_factor=1.0).count_factor(radius=RADIUS) == 1.0
    # a step at |x| = R/2 with factor 2 on a semicircle: fine share of its area, plus a quarter of the rest
    half = 2 * (np.arcsin(0.5) + 0.5 * np.sqrt(0.75)) / np.pi
    step_half = Grading(fine_half_width=RADIUS / 2, transition=0.0, coarse_factor=2.0)
    assert step_half.count_factor(radius=RADIUS) == pytest.approx(half + (1 - half) / 4, rel=1e-3)


def test_default_path_is_unchanged(uniform):
    again = make_packing(**KW, seed=7, grading=None)
    for name in ("pos", "radius", "contact_i", "contact_j"):
        np.testing.assert_array_equal(getattr(uniform, name), getattr(again, name))
    assert "grading" not in uniform.meta and "grading_diagnostics" not in uniform.meta


def test_graded_radii_follow_the_local_scale(graded):
    x = graded.pos[:, 0]
    fine = np.abs(x) <= FINE_END
    coarse = np.abs(x) >= COARSE_START
    assert fine.sum() > 100 and coarse.sum() > 50
    ratio = graded.radius[coarse].mean() / graded.radius[fine].mean()
    assert ratio == pytest.approx(GRADING.coarse_factor, rel=0.10)
    # away from the transition band a disk is s times a radius of the nominal range, up to the
    # servo's common scale (about 1 %) and the floater growth; near the band the centres' drift
    # during the compaction (up to about 1 mm here) blurs this, so DRIFT is left out
    nominal = graded.radius / GRADING.scale(x)
    for zone in (np.abs(x) <= FINE_END - DRIFT, np.abs(x) >= COARSE_START + DRIFT):
        outside = (nominal[zone] < 0.97 * R_MIN) | (nominal[zone] > 1.03 * R_MAX)
        assert zone.sum() > 40 and outside.mean() <= 0.02
    diag = graded.meta["grading_diagnostics"]
    assert diag["fine_zone"]["n_particles"] == int(fine.sum())
    assert diag["coarse_zone"]["mean_radius_m"] == pytest.approx(graded.radius[coarse].mean())
    assert graded.meta["grading"] == {"fine_half_width_m": 2.5e-3, "transition_m": 2.5e-3, "coarse_factor": 2.0,
                                      "profile": "half-cosine in |x|"}


def test_particle_count_drops_by_the_area_weighted_factor(uniform, graded):
    expected = GRADING.count_factor(radius=RADIUS)
    assert 0.4 < expected < 0.65
    assert graded.n_particles / uniform.n_particles == pytest.approx(expected, rel=0.10)
    assert graded.meta["grading_diagnostics"]["expected_count_factor"] == pytest.approx(expected)


def test_graded_packing_has_no_holes_and_carries_the_load(uniform, graded):
    m = graded.meta
    assert abs(m["isotropic_stress_pa"] - 1e5) <= 0.25e5
    assert m["floater_fraction_before_carving"] < 0.02
    assert 0.10 < m["specimen_porosity"] < 0.22
    # same porosity in every band (rasterised solid fraction) as the uniform packing: at this size
    # the uniform packing's own bands differ from its mean by up to 0.025 (seeds 7 to 10)
    points = _grid(0.04e-3)
    dist, idx = cKDTree(graded.pos).query(points, k=8)
    covered = np.any(dist < graded.radius[idx], axis=1)
    holes = np.min(dist - graded.radius[idx], axis=1) / (GRADING.scale(points[:, 0]) * R_MAX)
    d_u, i_u = cKDTree(uniform.pos).query(points, k=8)
    covered_uniform = np.any(d_u < uniform.radius[i_u], axis=1)
    solid_uniform = covered_uniform[_interior(points, 0.0, RADIUS)].mean()
    for name, (lo, hi) in BANDS.items():
        band = _interior(points, lo, hi)
        assert band.sum() > 2000, name
        assert covered[band].mean() == pytest.approx(solid_uniform, abs=0.05), name
        # the largest empty disk, in units of the local largest radius: a hole as big as a
        # largest local particle or more would show a badly filled interface
        assert holes[band].max() < 1.5, name
    # contacts per interior particle, in every band, comparable to the fine zone
    ci, cj = graded.contact_i, graded.contact_j
    contacts = np.bincount(ci, minlength=graded.n_particles) + np.bincount(cj, minlength=graded.n_particles)
    fine = contacts[_interior(graded.pos, *BANDS["fine"])].mean()
    assert fine > 3.0
    for name in ("transition", "coarse"):
        assert contacts[_interior(graded.pos, *BANDS[name])].mean() >= 0.8 * fine, name
    # each band is jammed and carries load: its contact stress is of the order of the global one
    branch = graded.pos[cj] - graded.pos[ci]
    length = np.linalg.norm(branch, axis=1)
    r1, r2 = graded.radius[ci], graded.radius[cj]
    force = 2 * np.minimum(r1, r2) / (r1 + r2) * m["reference_modulus_pa"] * (r1 + r2 - length)
    where = 0.5 * (graded.pos[ci] + graded.pos[cj])
    cell = 0.04e-3 ** 2
    for name, (lo, hi) in BANDS.items():
        band = _interior(where, lo, hi)
        sigma = np.sum(force[band] * length[band]) / (2 * _interior(points, lo, hi).sum() * cell)
        assert 0.4 * m["isotropic_stress_pa"] < sigma < 2.5 * m["isotropic_stress_pa"], name


def test_graded_genesis_is_deterministic(graded):
    again = make_packing(**KW, seed=7, grading=GRADING)
    for name in ("pos", "radius", "contact_i", "contact_j"):
        np.testing.assert_array_equal(getattr(graded, name), getattr(again, name))
    other = make_packing(**KW, seed=8, grading=GRADING)
    assert other.pos.shape != graded.pos.shape or not np.array_equal(other.pos, graded.pos)


@pytest.mark.parametrize("kwargs, match", [
    (dict(fine_half_width=-1e-3, transition=1e-3, coarse_factor=2.0), "fine_half_width must be >= 0"),
    (dict(fine_half_width=1e-3, transition=-1e-3, coarse_factor=2.0), "transition must be >= 0"),
    (dict(fine_half_width=1e-3, transition=1e-3, coarse_factor=0.5), "coarse_factor must be >= 1"),
    (dict(fine_half_width=float("nan"), transition=1e-3, coarse_factor=2.0), "must be finite"),
    (dict(fine_half_width="4", transition=1e-3, coarse_factor=2.0), "must be a number"),
])
def test_bad_grading_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Grading(**kwargs)


def test_make_packing_refuses_bad_grading():
    with pytest.raises(ValueError, match="must be a Grading"):
        make_packing(**KW, seed=1, grading={"fine_half_width": 1e-3})
    with pytest.raises(ValueError, match="too large"):
        make_packing(**KW, seed=1, grading=Grading(fine_half_width=1e-3, transition=1e-3, coarse_factor=8.0))


def _args(**flags):
    base = {"grading_fine_half_width_mm": None, "grading_transition_mm": None, "grading_coarse_factor": None}
    base.update(flags)
    return argparse.Namespace(**base)


def test_cli_grading_from_flags_or_config():
    section = {"grading": {"fine_half_width_mm": 4.0, "transition_mm": 6.0, "coarse_factor": 2.0}}
    assert _grading(_args(), {}, where="c.yaml") is None
    assert _grading(_args(), section, where="c.yaml") == Grading(4e-3, 6e-3, 2.0)
    flags = _args(grading_fine_half_width_mm=3.0, grading_transition_mm=1.0, grading_coarse_factor=1.5)
    assert _grading(flags, section, where="c.yaml") == Grading(3e-3, 1e-3, 1.5)  # flags win
    with pytest.raises(ValueError, match="missing --grading-transition-mm"):
        _grading(_args(grading_fine_half_width_mm=3.0, grading_coarse_factor=1.5), {}, where="c.yaml")
    with pytest.raises(ValueError, match=r"c.yaml: particles.grading: missing keys \['coarse_factor'\]"):
        _grading(_args(), {"grading": {"fine_half_width_mm": 4.0, "transition_mm": 6.0}}, where="c.yaml")
    with pytest.raises(ValueError, match="c.yaml: particles.grading: Grading: coarse_factor must be >= 1"):
        _grading(_args(), {"grading": {"fine_half_width_mm": 4.0, "transition_mm": 6.0, "coarse_factor": 0.5}},
                 where="c.yaml")


def test_cli_builds_a_graded_packing(tmp_path, capsys):
    out = tmp_path / "graded.npz"
    common = ["build", "packing", "--out", str(out), "--r-min-mm", "0.25", "--size-ratio", "2",
              "--diameter-mm", "16", "--notch-length-mm", "4", "--notch-width-mm", "1.0", "--seed", "3"]
    assert main(common + ["--grading-fine-half-width-mm", "2", "--grading-transition-mm", "2",
                          "--grading-coarse-factor", "1.6"]) == 0
    assert "graded (fine" in capsys.readouterr().out
    packing = load_packing(out)
    assert packing.meta["grading"]["coarse_factor"] == 1.6
    assert packing.meta["grading"]["fine_half_width_m"] == pytest.approx(2e-3)
    assert packing.meta["n_particles"] == packing.n_particles
    bad = tmp_path / "bad.npz"
    rc = main(["build", "packing", "--out", str(bad), *common[4:], "--grading-coarse-factor", "2"])
    assert rc == 2 and not bad.exists()
    assert "--grading-* flags go together" in capsys.readouterr().err
