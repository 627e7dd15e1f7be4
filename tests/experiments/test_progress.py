"""The progress display: counts, and an ETA weighted by the work each iteration costs."""

import io

from planboot.experiments import progress
from planboot.experiments.progress import Progress


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_eta_uses_the_work_done_not_the_iteration_count(monkeypatch):
    clock = Clock()
    monkeypatch.setattr(progress.time, "monotonic", clock)
    out = io.StringIO()
    p = Progress(100, "reproduce", stream=out)
    p.update(0, "runs 0/4 done", work_done=0.0)
    clock.t += 60.0
    # 10 of 100 iterations stored, but they were the expensive ones: half the work in 60 s
    p.update(10, "runs 1/4 done", work_done=0.5)
    last = out.getvalue().strip().splitlines()[-1]
    assert "10/100 iterations" in last and "60s elapsed" in last and "~60s left" in last
    assert last.endswith("runs 1/4 done")


def test_a_resumed_display_counts_from_where_it_started(monkeypatch):
    clock = Clock()
    monkeypatch.setattr(progress.time, "monotonic", clock)
    out = io.StringIO()
    p = Progress(10, "drawer", stream=out)
    p.update(5)  # half was done before this process started
    assert "left" not in out.getvalue()
    clock.t += 20.0
    p.update(6)  # 10 % in 20 s: 40 % to go is 80 s
    assert "~80s left" in out.getvalue().splitlines()[-1]
    clock.t += 80.0
    p.update(10)
    assert "10/10 iterations" in out.getvalue().splitlines()[-1] and "left" not in out.getvalue().splitlines()[-1]
