"""Disturbance FMU: the external force F_ext(t), a pulse train, via ``core.PulseTrain``.

The paper pushes the carriage at 7, 9, 11 (and 13) s without giving shape,
width or size; all are parameters here. The output is the force at the FMU's
current time.
"""

from __future__ import annotations

from fmu_support import BOOLEAN, INTEGER, OUTPUT, PARAMETER, REAL, STRING, Fmi2Slave, Var

from pmlm_model import core

_D = core.PulseTrain()


class Disturbance(Fmi2Slave):
    """External disturbance force on the PMLM carriage: a train of force pulses."""

    author = "pmlm_model"
    license = "MIT"

    VARIABLES = (
        Var("F_ext", REAL, OUTPUT, None, "N", "Disturbance force at the current time, +y positive"),
        Var("start_times", STRING, PARAMETER, ",".join(f"{t:g}" for t in _D.start_times), None,
            "Pulse start times in s, separated by commas or spaces"),
        Var("width", REAL, PARAMETER, _D.width, "s", "Duration of each pulse (> 0)", min=0.0),
        Var("amplitude", REAL, PARAMETER, _D.amplitude, "N", "Peak force of each pulse"),
        Var("alternate", BOOLEAN, PARAMETER, _D.alternate, None,
            "Flip the sign of every second pulse"),
        Var("shape", INTEGER, PARAMETER, _D.shape, None, "0 rectangular, 1 raised cosine",
            min=0, max=1),
    )
    DEFAULT_EXPERIMENT = (0.0, 20.0, 1e-3)

    def _invalidate(self):
        self._train = None

    def _pulses(self) -> core.PulseTrain:
        if self._train is None:
            v = self._val
            self._train = core.PulseTrain(
                start_times=core.disturbance.parse_times(v["start_times"]),
                width=v["width"],
                amplitude=v["amplitude"],
                alternate=bool(v["alternate"]),
                shape=int(v["shape"]),
            )
        return self._train

    def _initialize(self):
        self._pulses()

    def _output(self, name):
        return self._pulses().force(self._t)
