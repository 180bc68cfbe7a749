"""The progress bar observer of `egbm simulate` (the snapshot recorder: experiments tests)."""

import io
from types import SimpleNamespace

from egbm.dem.observers import ProgressBar, wants_progress_bar


def test_progress_bar_counts_steps_and_shows_load_and_breaks(monkeypatch):
    stream = io.StringIO()
    monkeypatch.setattr("sys.stderr", stream)
    bar = ProgressBar(1000, label="run")
    history = []
    for step, broken in ((200, 0), (400, 3)):
        history.append({"load_N": 12.5 * step, "broken": broken})
        bar.on_record(SimpleNamespace(step=step), history)
    assert bar._bar.n == 400
    bar.on_finish(None)
    text = stream.getvalue()
    assert "run" in text and "broken=3" in text and "load_N=5000" in text


def test_progress_bar_only_on_a_terminal():
    assert not wants_progress_bar(io.StringIO())
    assert wants_progress_bar(SimpleNamespace(isatty=lambda: True))
