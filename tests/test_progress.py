"""The progress helper: plain lines off a terminal (as before), a bar with time left on one."""

from __future__ import annotations

import io

from fxdelay.common.progress import Progress, is_terminal


def test_plain_lines_when_not_a_terminal():
    lines = []
    with Progress(3, "DIDA seed 0", say=lines.append, stream=io.StringIO()) as p:
        assert not p.is_bar
        for k in range(1, 4):
            p.step(f"iteration {k}/3")
        p.note("done")
    assert lines == ["iteration 1/3", "iteration 2/3", "iteration 3/3", "done"]


def test_bar_shows_count_and_time_left():
    out, lines = io.StringIO(), []
    with Progress(4, "FQI seed 1", say=lines.append, stream=out, bar=True, initial=1) as p:
        assert p.is_bar
        p.step("iteration 2/4: validation +1.0 %")
    text = out.getvalue()
    assert "FQI seed 1: 2/4" in text and "left" in text and "validation +1.0 %" in text
    assert lines == []  # the bar replaces the plain lines


def test_environment_forces_the_choice(monkeypatch):
    monkeypatch.setenv("FXDELAY_PROGRESS", "plain")
    assert not is_terminal()
    monkeypatch.setenv("FXDELAY_PROGRESS", "bar")
    assert is_terminal(io.StringIO())
    monkeypatch.delenv("FXDELAY_PROGRESS")
    assert not is_terminal(io.StringIO())


def test_a_callers_callback_gets_every_line_even_on_a_terminal(monkeypatch):
    from fxdelay.common.progress import stderr_line

    monkeypatch.setenv("FXDELAY_PROGRESS", "bar")
    lines = []
    with Progress(2, "sweep", say=lines.append, stream=io.StringIO()) as p:
        assert not p.is_bar  # not a stderr printer: plain lines
        p.step("trial 1")
    assert lines == ["trial 1"]
    with Progress(2, "sweep", say=stderr_line, stream=io.StringIO()) as p:
        assert p.is_bar
