"""``egbm synth`` subcommands, driven through their own argparse registration."""

from __future__ import annotations

import argparse

import pytest

from egbm.synth import cli, load_truth


def _run(argv):
    parser = argparse.ArgumentParser(prog="egbm")
    cli.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def test_photo_and_figure(tmp_path):
    out = tmp_path / "photos" / "specimen_1.png"
    assert _run(["synth", "photo", "--specimen", "1", "--seed", "3", "--out", str(out),
                 "--size-px", "300", "--composition", "0.5,0.25,0.15,0.1"]) == 0
    truth = load_truth(out)
    assert truth["params"]["composition_target"]["kfeldspar"] == 0.25
    assert truth["labels"].shape == (300, 300)
    fig = tmp_path / "fig.png"
    assert _run(["synth", "figure", "--photos", str(out), "--out", str(fig)]) == 0
    assert fig.stat().st_size > 10_000


@pytest.mark.parametrize("extra, match", [
    (["--composition", "0.5,0.5"], "composition"),
    (["--thresholds", "a,b,c"], "thresholds"),
    (["--pixel-size-mm", "0"], "pixel-size-mm"),
])
def test_bad_photo_options(tmp_path, extra, match):
    with pytest.raises(ValueError, match=match):
        _run(["synth", "photo", "--specimen", "1", "--seed", "0", "--out",
              str(tmp_path / "p.png"), "--size-px", "128", *extra])
    assert not (tmp_path / "p.png").exists()


def test_figure_of_missing_photo(tmp_path):
    with pytest.raises(FileNotFoundError):
        _run(["synth", "figure", "--photos", str(tmp_path / "none.png"), "--out",
              str(tmp_path / "f.png")])
