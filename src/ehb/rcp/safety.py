"""The hydraulic unit's safety logic as a pure state machine, counted in unit ticks.

No bus, no clock: the unit node feeds it the verdict of every command frame it
received in a tick (``frame``) and then asks for the tick's state (``tick``);
tests drive it tick by tick.

States and transitions (``ehb_bench.dbc``: ``Status`` 0 ok, 1 safe, 2 fallback):

* **unarmed**: until the first valid command the motor stays off and the valve
  closed (reported as safe), without counting a fault;
* **ok**: the last valid command is applied;
* **safe** (motor off, valve closed): entered on a frame that fails its E2E
  check (wrong CRC, repeated or skipped counter), on a frame asking for it
  (``Mode`` 1), or when no valid command arrived for ``timeout_ticks`` ticks
  (3 control periods); a bad frame makes its own tick safe even when good
  frames follow it in the same tick; left after two valid frames in a row;
* **fallback**: a fault that lasts ``fallback_ticks`` (0.5 s), or a valid
  frame asking for it (``Mode`` 2, the controller side's supervisor), latches
  the hydraulic fallback until power-up (docs/model.md §22: the de-energised
  valves connect the master cylinder to the wheels).

Every entry into the safe state is counted; ``tick`` returns the event texts
the node logs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ehb.rcp.protocol import OK, STATUS_FALLBACK, STATUS_OK, STATUS_SAFE


@dataclass
class UnitSafety:
    """E2E verdicts and timeouts in, the unit's status out (module notes).

    Parameters
    ----------
    timeout_ticks : int
        Unit ticks without a valid command after which the unit goes safe.
    fallback_ticks : int
        Unit ticks a fault must last to latch the hydraulic fallback.
    """

    timeout_ticks: int
    fallback_ticks: int
    armed: bool = False
    safe: bool = False
    fallback: bool = False
    safe_entries: int = 0
    last_valid: int = 0
    good_in_row: int = 2
    fault_since: int | None = None
    bad_tick: int = -1
    fallback_asked: bool = False
    pending: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.timeout_ticks < 1 or self.fallback_ticks < 1:
            raise ValueError(f"timeout_ticks ({self.timeout_ticks}) and fallback_ticks "
                             f"({self.fallback_ticks}) must be >= 1 unit tick")

    def frame(self, k: int, verdict: str, safe_request: bool = False,
              fallback_request: bool = False) -> bool:
        """Take a command frame's E2E verdict at tick ``k``; True when it may be applied.

        ``fallback_request`` (a valid frame's ``Mode`` 2) also asks for the safe state."""
        if verdict != OK:
            self.good_in_row = 0
            self.bad_tick = k
            self.pending.append(f"bad command frame: {verdict}")
            return False
        self.last_valid = k
        if not self.armed:
            self.armed = True
            self.pending.append("first command: armed")
        asks = safe_request or fallback_request
        self.good_in_row = 0 if asks else self.good_in_row + 1
        if fallback_request and not self.fallback_asked:
            self.fallback_asked = True
            self.pending.append("fallback requested by the controller")
        return True

    def tick(self, k: int) -> list[str]:
        """Update the state for tick ``k`` (after its frames); the events of this tick."""
        events, self.pending = self.pending, []
        timed_out = self.armed and k - self.last_valid > self.timeout_ticks
        want_safe = self.armed and (timed_out or self.good_in_row < 2 or self.bad_tick == k)
        if want_safe and not self.safe:
            self.safe = True
            self.safe_entries += 1
            self.fault_since = k
            events.append("safe state: " + ("command timeout" if timed_out
                                            else "bad or requested frame"))
        elif not want_safe and self.safe and not self.fallback:
            self.safe = False
            self.fault_since = None
            events.append("safe state left")
        if self.safe and not self.fallback and self.fallback_asked:
            self.fallback = True
            events.append("hydraulic fallback: requested")
        elif (self.safe and not self.fallback and self.fault_since is not None
                and k - self.fault_since >= self.fallback_ticks):
            self.fallback = True
            events.append("hydraulic fallback: the fault persists")
        return events

    @property
    def actuate(self) -> bool:
        """Whether the last valid command drives the actuators this tick."""
        return self.armed and not self.safe

    @property
    def status(self) -> int:
        """The ``Status`` signal: ok, safe (also while unarmed) or fallback."""
        if self.fallback:
            return STATUS_FALLBACK
        return STATUS_OK if self.actuate else STATUS_SAFE
