"""Progress of long plans: the core reports to whoever listens; the console draws it."""

from __future__ import annotations

import io

import numpy as np

from ftpgcs.console import StageBar
from ftpgcs.planning.progress import listening, report, reporting
from ftpgcs.planning.tspn import solve_tspn
from tests.conftest import random_field


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_reports_reach_the_innermost_listener_only_inside_its_block() -> None:
    outer: list[tuple[str, int, int]] = []
    inner: list[tuple[str, int, int]] = []
    assert not listening()
    with reporting(lambda *a: outer.append(a)):
        report("a", 1, 2)
        with reporting(lambda *a: inner.append(a)):
            report("b", 1, 1)
        report("a", 2, 2)
    report("c", 1, 1)
    assert outer == [("a", 1, 2), ("a", 2, 2)]
    assert inner == [("b", 1, 1)]


def test_the_tour_search_reports_its_kicks() -> None:
    seen: list[tuple[str, int, int]] = []
    centres = random_field(np.random.default_rng(4), 30, size_m=2500.0)
    with reporting(lambda *a: seen.append(a)):
        solve_tspn(centres, 80.0, np.zeros(2), kicks=600)
    kicks = [(done, total) for stage, done, total in seen if stage == "tour kicks"]
    assert kicks and all(total == 600 and 0 <= done < total for done, total in kicks)


def test_a_quick_plan_draws_nothing_and_a_log_gets_a_line_per_stage() -> None:
    quiet = io.StringIO()
    with StageBar(quiet) as bar:
        bar.update("tour", 1, 10)
    assert quiet.getvalue() == ""
    log = io.StringIO()
    with StageBar(log, log_after_s=0.0) as bar:
        for done in range(5):
            bar.update("tour", done, 5)
        bar.update("evaluate", 1, 2)
    lines = log.getvalue().splitlines()
    assert [line.split(" [")[0] for line in lines] == ["planning: tour", "planning: evaluate"]
    assert "1/2" in lines[1]


def test_on_a_terminal_the_bar_is_redrawn_in_place_and_erased() -> None:
    tty = _Terminal()
    with StageBar(tty, delay_s=0.0) as bar:
        bar.update("tour kicks", 15, 30)
    text = tty.getvalue()
    assert text.startswith("\r\x1b[2Kplanning: tour kicks [###############...............] 15/30")
    assert text.endswith("\r\x1b[2K")
