"""The progress display: drawn only on a terminal, silent in a redirected log, the same for every command."""

from __future__ import annotations

import io
from pathlib import Path

from cosim.results.progress import Progress, display_enabled

REPO = Path(__file__).resolve().parents[1]


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_nothing_is_written_to_a_stream_that_is_not_a_terminal(monkeypatch):
    monkeypatch.delenv("COSIM_PROGRESS", raising=False)
    log = io.StringIO()
    with Progress(100, "run", unit="step", stream=log, delay_s=0.0) as bar:
        for _ in range(100):
            bar.advance(t_s="0.1")
    assert not bar.shown and log.getvalue() == "" and bar.done == 100


def test_a_terminal_gets_a_bar_with_the_count(monkeypatch):
    monkeypatch.delenv("COSIM_PROGRESS", raising=False)
    terminal = _Terminal()
    with Progress(40, "paper", unit="run", stream=terminal, delay_s=0.0) as bar:
        assert bar.shown
        for _ in range(40):
            bar.advance()
        bar.add_total(10)
    text = terminal.getvalue()
    assert "paper" in text and "40/50" in text


def test_the_environment_switch_overrides_the_terminal_test(monkeypatch):
    monkeypatch.setenv("COSIM_PROGRESS", "0")
    assert not display_enabled(_Terminal())
    monkeypatch.setenv("COSIM_PROGRESS", "1")
    assert display_enabled(io.StringIO())


def test_the_run_observer_draws_only_on_a_terminal(monkeypatch):
    """A 3 s run redirected to a log once wrote 2 KB of carriage returns; now a log gets nothing."""
    import numpy as np

    from cosim.results.recorders import ProgressBar

    monkeypatch.delenv("COSIM_PROGRESS", raising=False)
    for stream, drawn in ((io.StringIO(), False), (_Terminal(), True)):
        observer = ProgressBar(stream=stream, after_s=0.0)
        observer.start(["time", "x"], total_steps=3000)
        for k in range(0, 3000, 100):
            observer.chunk(np.column_stack([np.arange(k, k + 100) * 1e-3, np.zeros(100)]))
        observer.finish(None)
        assert bool(stream.getvalue()) is drawn
        assert ("\r" in stream.getvalue()) is drawn


def test_a_terminal_that_reports_no_width_still_gets_a_bar(monkeypatch):
    """A fresh pseudo-terminal reports 0 columns: the bar is drawn 80 wide instead of not at all."""
    import os
    import pty

    from cosim.results.progress import FALLBACK_COLUMNS, terminal_columns

    monkeypatch.delenv("COSIM_PROGRESS", raising=False)
    master, slave = pty.openpty()
    try:
        with os.fdopen(slave, "w") as terminal:
            assert os.get_terminal_size(terminal.fileno()).columns == 0
            assert terminal_columns(terminal) == FALLBACK_COLUMNS
            with Progress(10, "run", unit="step", stream=terminal, delay_s=0.0) as bar:
                for _ in range(10):
                    bar.advance()
            os.set_blocking(master, False)
            drawn = os.read(master, 100_000).decode("utf-8", "replace")
    finally:
        os.close(master)
    assert "run:" in drawn and "/10" in drawn and "|" in drawn


class _Recorded(Progress):
    """A progress display that remembers, when closed, how far it got and how far it was to go."""

    closed: list[tuple[str, int, int]] = []

    def __init__(self, total, desc, unit="it", **kwargs):
        super().__init__(total, desc, unit, **kwargs)
        self.total, self.desc = total, desc

    def close(self) -> None:
        if self.total is not None:
            _Recorded.closed.append((self.desc, self.done, self.total))
            self.total = None
        super().close()


def test_the_identify_and_circular_test_bars_end_with_their_last_file(tmp_path, monkeypatch):
    """Each bar counts the writing and every plot, so it does not sit at its end while they are drawn."""
    import cosim.identification.procedure as procedure
    import cosim.results.progress as progress
    from cosim.cli import main

    monkeypatch.setattr(procedure, "Progress", _Recorded)
    monkeypatch.setattr(progress, "Progress", _Recorded)
    _Recorded.closed = []
    assert main(["identify", "--axes", "x", "--param", "nonlinear=false", "--out", str(tmp_path / "i")]) == 0
    assert main(["circular-test", "--controller", "p", "--param", "nonlinear=false", "--out",
                 str(tmp_path / "c")]) == 0
    assert ("identify", 6, 6) in _Recorded.closed  # experiment, estimate, files, 3 plots
    assert ("circular-test", 6, 6) in _Recorded.closed  # cw, ccw, evaluation, tables, 2 polar plots
