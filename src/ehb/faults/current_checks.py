"""The motor-current detectors of the fault supervisor (``ehb.faults.monitor``).

Every control period the unit reports the motor current (the mean of its last
tick); :class:`CurrentChecks` judges it against the duty applied over the
period, the measured pressure (the pump's load) and the motor's data
(``MonitorSettings``, ``MotorData``):

* **current** (``_bounds``): with the motor held at a duty ``vm`` above the breakaway duty
  for a period, the current must lie between half the running current that
  Coulomb friction needs, ``Tc/(2 Cemf)``, and the stall current of that duty,
  ``vm Vs/Rm``, times ``STALL_CURRENT_MARGIN`` (1.25: a winding 15 % below its
  data-sheet resistance draws 1.18 times it); and a rotor held ``n_spin = ceil(tau_m ln 2 / T)``
  periods at a duty whose stall torque is at least 1.25 times breakaway plus
  pump load must have brought its current below 0.95 of the stall current (a healthy
  one is at most at 0.9 by then; a seized rotor stays at 1);
* **current while turning** (eq 1): the current model's rotor turning faster
  than ``TURNING_FRACTION`` (0.4) of the duty's no-load speed ``vm Vs/Cemf``
  over the whole period, yet the current at or above 0.95 of the duty's stall
  current ``vm Vs/Rm``: the back-EMF is gone (a seized rotor) or the winding is
  shorted. A healthy rotor then draws at most 0.6 of it (under 0.95 with a
  winding 15 % below its data-sheet resistance and a rotor 40 % slower than
  eq 1's), so no wait for a steady duty is needed;
* **current model** (eq 1, docs/model.md §2): the motor's own equations, stepped
  at the plant tick with the applied duty and the measured pressure as the pump
  load (``MotorData``), predict the rotor speed and so the current
  ``(vm Vs - Cemf w)/Rm``; the reported current may not differ from it by more
  than ``CURRENT_MODEL_FRACTION`` (0.25) of the full-duty stall current
  ``Vs/Rm``: a resistance off by 15 % (a hot winding) and a back-EMF constant
  off by 10 % move the current by at most about 0.2 of it at any duty. Not
  judged while the model's rotor turns slower than 0.1 of the no-load speed
  and the duty of this or the last period lies within 25 % of what breaks the
  rotor loose against the pump load (whether a rotor at rest starts, or one
  slowing down sticks, then hangs on the friction data), nor before the model
  has run ``n_spin`` periods.

Symbols as in ``ehb.faults.monitor``.
"""

from __future__ import annotations

import math

from ehb.faults.thresholds import MonitorSettings

#: the current's upper bound: this multiple of the duty's stall current vm Vs/Rm (a
#: winding 15 % below its data-sheet resistance, a cold one, draws 1/0.85 = 1.18 times it)
STALL_CURRENT_MARGIN = 1.25
#: the current-model detector: the largest difference from eq 1's current, as a fraction
#: of the full-duty stall current (module notes)
CURRENT_MODEL_FRACTION = 0.25
#: ... not judged near breakaway while the model's rotor turns slower than this fraction
#: of the no-load speed Vs/Cemf (at rest, or about to stick)
SLOW_ROTOR_FRACTION = 0.1
#: the current model's rotor turns faster than this fraction of the duty's no-load speed
#: vm Vs/Cemf over a whole period: a healthy rotor then draws at most 1 - 0.4 of its
#: duty's stall current vm Vs/Rm, and still under 0.95 of it with a winding 15 % below
#: its data-sheet resistance and a rotor 40 % slower than eq 1's; a seized one draws
#: all of it
TURNING_FRACTION = 0.4


class CurrentChecks:
    """The current detectors (module notes) and the current model's rotor speed.

    ``check`` is called once per control period with the reported current and the
    supervisor's histories of applied duty and measured pressure (the period just
    ended last); it returns the detector that fired, or None.
    """

    def __init__(self, settings: MonitorSettings) -> None:
        self.settings = settings
        self.reset()

    def reset(self) -> None:
        """The current model's rotor at rest."""
        self._w = 0.0                      # the current model's rotor speed (rad/s)

    def check(self, current_a: float, vm_hist: list[float], y_hist: list[float],
              supply_v: float = math.nan) -> str | None:
        """The bounds check, then the current model (which steps its rotor)."""
        return (self._bounds(current_a, vm_hist, y_hist)
                or self._model(current_a, vm_hist, y_hist, supply_v))

    def _model(self, current_a: float, vm_hist: list[float], y_hist: list[float],
               supply: float) -> str | None:
        """Eq 1's current over the period just ended against the reported one."""
        md = self.settings.motor
        if md is None or not vm_hist:
            return None
        y = y_hist[-1]
        w0 = self._w
        self._w, predicted = md.advance(self._w, vm_hist[-1], y,
                                        supply if math.isfinite(supply) else None)
        # a rotor that turns fast (eq 1's, over the whole period) cannot draw its duty's
        # stall current: that needs the back-EMF gone (a seized rotor) or the winding
        # shorted
        s, vm = self.settings, vm_hist[-1]
        turning = TURNING_FRACTION * vm * md.supply_voltage_v / md.emf_constant_vs
        if (min(w0, self._w) > turning and vm >= s.breakaway_duty and math.isfinite(current_a)
                and current_a >= 0.95 * vm * s.stall_current_per_duty_a):
            return "current-turning"
        # at rest or nearly, near breakaway: whether the rotor starts (or sticks) hangs
        # on the friction data; a turning rotor is past that question
        slow = self._w < SLOW_ROTOR_FRACTION * md.supply_voltage_v / md.emf_constant_vs
        if (len(vm_hist) < self.settings.n_spin + 1 or not math.isfinite(current_a)
                or (slow and any(md.near_breakaway(v, y) for v in vm_hist[-2:]))):
            return None
        limit = CURRENT_MODEL_FRACTION * md.supply_voltage_v / md.resistance_ohm
        return "current-model" if abs(current_a - predicted) > limit else None

    def _bounds(self, current_a: float, vm_hist: list[float], y_hist: list[float]) -> str | None:
        """The current within what the duty allows (module notes)."""
        s = self.settings
        if len(vm_hist) < max(s.n_spin, 2) or not math.isfinite(current_a):
            return None
        vm = vm_hist[-1]
        if vm >= s.breakaway_duty:
            stall = vm * s.stall_current_per_duty_a
            if vm >= vm_hist[-2] and current_a > STALL_CURRENT_MARGIN * stall:
                return "current"
            # not after a higher duty: a rotor slowing down may draw little or, with the
            # half-bridge, negative current
            if vm >= max(vm_hist[-s.n_spin - 1:]) and current_a < 0.5 * s.running_current_a:
                return "current"
        # a rotor that turns: held for n_spin periods at a duty whose running load current
        # is at most 0.8 of its stall current, the current has fallen to at most
        # 0.8 + 0.2 exp(-n_spin T/tau_m) <= 0.9 of it (spin-up decays with the mechanical
        # time constant tau_m, docs/model.md §2); a seized rotor stays at 1
        y = y_hist[-1]
        # at v_min the stall torque is 1.25 x breakaway plus pump load: the rotor turns
        load = s.breakaway_current_a + s.load_current_per_mpa_a * max(y, 0.0)
        v_min = load / (0.8 * s.stall_current_per_duty_a)
        recent = vm_hist[-s.n_spin:]
        if min(recent) >= v_min and current_a >= 0.95 * vm * s.stall_current_per_duty_a:
            return "current-stall"
        return None
