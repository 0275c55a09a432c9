"""Fixed communication step, Gauss-Seidel or Jacobi coupling (FMPy's simulateCS loop).

Each macro step: doStep of every port (coupling.py) -> advance the time -> track
the bound signal -> record on the output grid. No restore follows a fixed step,
so every doStep promises noSetFMUStatePriorToCurrentPoint. A step that ends on the
output grid reads every output of each port right after its doStep (one
fmi2GetReal per port instead of the step's own and the recorder's).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from ..engine.coupling import gauss_seidel_step, jacobi_step
from ..engine.interrupt import REQUESTED, stop_here
from ..engine.plan import Plan
from ..engine.recorder import Recorder


class FixedStep:
    """A fixed communication step. After a run: ``steps`` done, ``extremes`` (min, max)
    of the bound signal over every step."""

    def __init__(self, jacobi: bool) -> None:
        self.jacobi = jacobi
        self.steps = 0
        self.extremes = (math.inf, -math.inf)
        self.stats: dict[str, Any] = {}

    def __call__(self, plan: Plan, rec: Recorder,
                 progress: Callable[[int], None] | None) -> int:
        """Step from start to stop; returns the number of macro steps done."""
        ex = plan.experiment
        n, h0, t0, stop, every = ex.n_steps, ex.step, ex.start, ex.stop, plan.grid.decimation
        step = jacobi_step if self.jacobi else gauss_seidel_step
        ports = plan.order
        #: the same ports, reading every output in the step: for the steps that record
        recording = [replace(p, read_step=p.read_all) for p in ports]
        tick = max(1, n // 200)
        lo, hi = math.inf, -math.inf
        bound_buf, bound_i = plan.bound if plan.bound else (None, 0)
        stop_requested = REQUESTED.is_set
        k = 0
        try:
            for k in range(n):
                t = t0 + k * h0
                h = h0 if k < n - 1 else stop - t
                if stop_requested():
                    raise stop_here(t)
                record = (k + 1) % every == 0 or k == n - 1
                step(recording if record else ports, t, h, False)
                t_next = t + h
                if bound_buf is not None:
                    y = bound_buf[bound_i]
                    if y < lo:
                        lo = y
                    if y > hi:
                        hi = y
                if record:
                    rec.sample(t_next)
                if progress is not None and k % tick == 0:
                    progress(k)
            k = n
        finally:
            self.steps = k
            self.extremes = (lo, hi)
            if progress is not None:
                progress(n)
        return n
