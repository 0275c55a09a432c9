"""The paper's simulation cases (Sec. V-A, DESIGN 7) built in code."""

from __future__ import annotations

from .core import ControllerParams, Reference, ReferenceKind
from .monolithic import ClosedLoop

#: What the paper reports for each simulation case (DESIGN 7).
PAPER_SAYS = {
    "paper_sim_step_unconstrained": "peak 102.8 mm > 101 mm, settles ~0.01 s",
    "paper_sim_step_constrained": "max 100 mm, settles 0.15 s",
    "paper_sim_sine_unconstrained": "peak 102 mm > 101 mm, stable at 2 s",
    "paper_sim_sine_constrained": "stable at 0.2 s, error within +-0.02 mm",
}


def sim_case(name: str) -> tuple[ClosedLoop, float]:
    """(loop, t_stop) of a paper simulation case, e.g. ``paper_sim_sine_constrained``."""
    parts = name.split("_")
    if len(parts) != 4 or parts[:2] != ["paper", "sim"] or parts[2] not in ("step", "sine") \
            or parts[3] not in ("constrained", "unconstrained"):
        raise KeyError(f"unknown paper case {name!r}; known: {', '.join(PAPER_SAYS)}")
    ctrl = ControllerParams(constrained=parts[3] == "constrained", Kp=100.0)
    if parts[2] == "step":
        step = Reference(ReferenceKind.STEP, 0.1)
        return ClosedLoop(controller=ctrl, reference=step, y0=0.0), 1.0
    ref = Reference(ReferenceKind.SINE, 0.1, 0.25)
    return ClosedLoop(controller=ctrl, reference=ref, y0=0.05), 25.0
