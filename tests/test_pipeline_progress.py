"""``bayeskino run``'s progress when the output is not a terminal: plain lines (issue 23, item 5)."""

from __future__ import annotations

import io
from collections import Counter

import numpy as np
from rich.progress import Progress

from bayeskino.containers import TrialResult
from bayeskino.evaluation.executors import map_tasks
from bayeskino.pipeline import _failures, _PlainProgress, _progress


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_stream_that_is_no_terminal_gets_plain_lines_and_a_terminal_the_bar() -> None:
    assert isinstance(_progress(True, io.StringIO()), _PlainProgress)
    assert isinstance(_progress(True, _Tty()), Progress)
    quiet = _progress(False, io.StringIO())
    assert isinstance(quiet, Progress) and quiet.disable


def test_trial_lines_every_tenth_every_minute_and_at_the_end() -> None:
    out, clock = io.StringIO(), _Clock()
    bar = _PlainProgress(out, clock=clock)
    failed: Counter[str] = Counter()
    with bar:
        task = bar.add_task("trials", total=100, detail="")
        for n in range(1, 101):
            clock.t = 3.0 * n if n <= 50 else 150.0 + 70.0 * (n - 50)  # slower trials after the 50th
            ok = n % 7 != 0
            failed.update([] if ok else ["bayeskino"])
            bar.update(task, completed=n, detail=_failures(failed))
    lines = out.getvalue().splitlines()
    assert lines[0] == "trials 10/100, 30 s (failed so far: bayeskino 1)"
    assert lines[4] == "trials 50/100, 150 s (failed so far: bayeskino 7)"
    # from the 51st on each trial takes over a minute: a line for every one
    assert lines[5] == "trials 51/100, 220 s (failed so far: bayeskino 7)"
    assert lines[-1] == "trials 100/100, 3650 s (failed so far: bayeskino 14)"
    assert len(lines) == 5 + 50


def test_stage_lines_once_per_advance_and_no_repeats() -> None:
    out, clock = io.StringIO(), _Clock()
    bar = _PlainProgress(out, clock=clock)
    task = bar.add_task("HSMM per slice", total=3, detail="")
    for k in range(3):
        clock.t = 20.0 * (k + 1)
        bar.advance(task)
        bar.update(task, completed=k + 1)  # the same count again prints nothing
    assert out.getvalue().splitlines() == [f"HSMM per slice {k}/3, {20 * k} s" for k in (1, 2, 3)]
    assert _failures(Counter()) == ""


def _trial(ctx, task):
    return [TrialResult(task, "bayeskino", task, np.array([0, 1]), task % 2 == 0, "" if task % 2 == 0 else "x", 1.0,
                        np.ones(3))]  # fmt: skip


def test_map_tasks_hands_each_result_before_the_count() -> None:
    seen: list = []
    out = map_tasks(_trial, None, list(range(5)), executor="inline", progress=lambda n: seen.append(n),
                    on_result=lambda rows: seen.append(rows[0].trial))  # fmt: skip
    assert seen == [0, 1, 1, 2, 2, 3, 3, 4, 4, 5]
    assert [rows[0].success for rows in out] == [True, False, True, False, True]
