"""RobustBoundedController: the law of pmlm_model.interfaces.controller via ``core.control``.

Behaviour only: the variables are the interface table; the equations are the core's.
No state: direct feedthrough, the outputs are a function of the current inputs (not of
time), computed once after the inputs change, so after setting the inputs at time t a
read of v before the step already reflects them, as a Gauss-Seidel master needs (Model
Exchange: at each of the host's right-hand sides). A co-simulation step only advances
time and warns (Warning, once per crossing) when the communication step exceeds the
sampled-data stability limit ``h_stable`` (docs/design.md, section 'Sampled-data
stability near the bound').

Output derivatives (order 1, ``core.control_rates``): the chain rule through the
inputs. Their rates are the input derivatives the master set (canInterpolateInputs);
one not set is taken from the input that is its rate where there is one (y_dot for y,
y_ref_dot for y_ref, y_ref_ddot for y_ref_dot) and is 0 otherwise (y_dot, y_ref_ddot
held).
"""

from __future__ import annotations

from dataclasses import fields
from operator import itemgetter

from model import Model, ShorterStep

from pmlm_model import core
from pmlm_model.interfaces import controller as interface
from pmlm_model.interfaces.var import OUTPUT, names

_PARAM_FIELDS = tuple(f.name for f in fields(core.ControllerParams) if f.init)
#: The interface's outputs, picked by name from core.ControlOutput.
_PICK = tuple(core.ControlOutput._fields.index(n) for n in names(interface.VARIABLES, OUTPUT))
_pick = itemgetter(*_PICK)
_H_STABLE = names(interface.VARIABLES, OUTPUT).index("h_stable")


class Controller(Model):
    """Robust bounded controller, eq (25), with the tan state transformation."""

    INTERFACE = interface
    TIME_DEPENDENT_OUTPUTS = False  # a function of the inputs and parameters only

    def _parameters(self) -> core.ControllerParams:
        v = self._val
        return core.ControllerParams(
            **{k: v[k] for k in _PARAM_FIELDS if k != "constrained"},
            constrained=bool(v["constrained"]),
        )

    def _shorter_step_may_succeed(self, exc: Exception) -> bool:
        """The measured y outside (y_min, y_max): a trial step that left the bound, which a
        shorter step from the saved state may not. Anything else: no step can succeed."""
        return isinstance(exc, ShorterStep) or (isinstance(exc, core.BoundError)
                                                 and exc.name == "y")

    def _compute_all(self):
        v = self._val
        po = self._po
        if po is None:
            po = self._params()
        args = (v["y"], v["y_dot"], v["y_ref"], v["y_ref_dot"], v["y_ref_ddot"])
        out = core.control(po, *args)
        self._last_control = (po, args, out)  # for _output_rates at the same point
        return _pick(out)

    def _output_rates(self):
        v = self._val
        po = self._params()
        args = (v["y"], v["y_dot"], v["y_ref"], v["y_ref_dot"], v["y_ref_ddot"])
        last = getattr(self, "_last_control", None)
        base = last[2] if last is not None and last[0] is po and last[1] == args else None
        out = core.control_rates(
            po, *args,
            self._rate("y", v["y_dot"]), self._rate("y_dot"),
            self._rate("y_ref", v["y_ref_dot"]), self._rate("y_ref_dot", v["y_ref_ddot"]),
            self._rate("y_ref_ddot"), base=base)
        return _pick(out)

    def _initialize(self):
        self._params()
        self._above = False
        #: (parameters, inputs, core.ControlOutput) of the last control law evaluated
        self._last_control = None

    def _step(self, t, h):
        h_stable = self._output_value(_H_STABLE)
        if h > h_stable:
            if not getattr(self, "_above", False):
                self._above = True
                self._warning(
                    f"communication step {h!r} s exceeds h_stable = {h_stable!r} s: the "
                    "zero-order-hold loop is unstable at this state (docs/design.md, section "
                    "'Sampled-data stability near the bound'); reduce the step"
                )
        else:
            self._above = False

    def _extra_state(self):
        return {"above": getattr(self, "_above", False)}

    def _restore(self, extra):
        self._above = bool(extra.get("above", False))
