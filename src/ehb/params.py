"""The plant's parameter set: every physical value, with unit, range and reason.

The paper (Xiong et al. 2018) gives no parameter table. The defaults below are
physically plausible values for a passenger-car motor-pump EHB, chosen so that
the open-loop behaviour is close to the paper's identified model (docs/model.md §11):
poles near 0.976 and 0.866 at 10 ms, static gain near 28 MPa per unit of
linearised motor input, about 0.05 s pressurising and 0.03 s release delay.

Units are SI inside the plant (Pa, m^3, s, rad, N m). Each section is a frozen
dataclass that checks its own ranges; ``PlantParams.from_toml`` loads a user's
set, section by section, and rejects unknown names and out-of-range values with
a message naming the parameter.

Symbols (docs/model.md §2-7): ``Rm`` motor resistance, ``Cemf`` back-EMF constant,
``kfric`` viscous friction, ``Jm`` inertia, ``D`` pump displacement, ``eta_mech``
pump efficiency, ``kleak`` leakage, ``RT``/``RH`` resistances, ``tauT`` tube
delay, ``Hh`` hose compliance, ``beta`` bulk modulus, ``Vw`` wheel volume,
``Cv``/``av``/``theta_v`` valve orifice law.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar


def _p(default: float, unit: str, lo: float, hi: float, why: str) -> Any:
    """A parameter field: default value, unit, allowed closed range, reason."""
    return field(default=default, metadata={"unit": unit, "range": (lo, hi), "why": why})


class _Section:
    """Shared validation for the frozen parameter sections."""

    section: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            lo, hi = f.metadata["range"]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(
                    f"parameter {self.section}.{f.name} must be a number "
                    f"({f.metadata['unit']}), got {value!r}"
                )
            if not math.isfinite(value) or not lo <= value <= hi:
                raise ValueError(
                    f"parameter {self.section}.{f.name} = {value!r} is out of range: "
                    f"it must lie in [{lo:g}, {hi:g}] {f.metadata['unit']}"
                )
            if isinstance(f.default, float):
                object.__setattr__(self, f.name, float(value))
            elif value != int(value):
                raise ValueError(
                    f"parameter {self.section}.{f.name} = {value!r} must be a whole number"
                )
            else:
                object.__setattr__(self, f.name, int(value))


@dataclass(frozen=True)
class MotorParams(_Section):
    """12 V brushed DC motor (eq 1), inductance neglected as in the paper."""

    section: ClassVar[str] = "motor"
    supply_voltage_v: float = _p(12.0, "V", 6.0, 48.0, "12 V vehicle supply (docs/model.md §1)")
    resistance_ohm: float = _p(0.08, "ohm", 1e-3, 10.0,
                               "winding+brushes+wiring: 150 A stall, a 500 W class motor")
    emf_constant_vs: float = _p(0.0286, "V s/rad", 1e-4, 1.0,
                                "about 4000 rpm no-load speed at 12 V")
    viscous_friction_nms: float = _p(2e-4, "N m s/rad", 0.0, 0.1,
                                     "bearing and seal drag, small beside back-EMF damping")
    coulomb_friction_nm: float = _p(1.20, "N m", 0.0, 20.0,
                                    "running friction of motor, eccentric and piston springs")
    breakaway_torque_nm: float = _p(1.29, "N m", 0.0, 20.0,
                                    "static friction: PWM below 0.3 gives no motion (Fig 5a)")
    inertia_kgm2: float = _p(6.2e-4, "kg m^2", 1e-6, 1.0,
                             "rotor, eccentric and plungers: 0.06 s mechanical time constant")
    drive_quadrants: int = _p(2, "-", 1, 2,
                              "2: half-bridge, current may reverse (eq 1); 1: single switch")


@dataclass(frozen=True)
class PumpParams(_Section):
    """Four-piston pump with check valves (eq 2): flow only forward."""

    section: ClassVar[str] = "pump"
    displacement_m3_per_rad: float = _p(9.0e-8, "m^3/rad", 1e-10, 1e-5,
                                        "0.57 cm^3/rev: about 28 MPa stall pressure at full PWM")
    mech_efficiency: float = _p(0.81, "-", 0.1, 1.0,
                                "small piston pump; calibrated: identified gain 28.5 MPa/u")
    leak_m3_per_s_pa: float = _p(2.0e-14, "m^3/(s Pa)", 0.0, 1e-10,
                                 "internal slip: about 1 % of full flow at 10 MPa")


@dataclass(frozen=True)
class LineParams(_Section):
    """Brake tube (eq 3) and hose (eq 4) between the pump and the wheel cylinders."""

    section: ClassVar[str] = "line"
    tube_resistance_pa_s_per_m3: float = _p(2.0e9, "Pa s/m^3", 0.0, 1e13,
                                            "0.04 MPa drop at 20 cm^3/s in the steel tube")
    tube_delay_s: float = _p(0.015, "s", 0.0, 0.2,
                             "effective transport delay incl. check-valve cracking, both ways")
    hose_resistance_pa_s_per_m3: float = _p(5.0e9, "Pa s/m^3", 1e6, 1e13,
                                            "0.1 MPa drop at 20 cm^3/s through hoses and ports")
    hose_compliance_m3_per_pa: float = _p(4.0e-14, "m^3/Pa", 1e-16, 1e-10,
                                          "Hh: hose expansion, 0.04 cm^3/MPa for the circuit")


@dataclass(frozen=True)
class WheelParams(_Section):
    """Four wheel cylinders controlled together as one pressure (eqs 5, 7)."""

    section: ClassVar[str] = "wheel"
    volume_m3: float = _p(6.0e-5, "m^3", 1e-7, 1e-2, "Vw: calipers and lines of four wheels")
    bulk_modulus_pa: float = _p(1.5e8, "Pa", 1e6, 3e9,
                                "effective beta incl. caliper and pad compliance: 0.4 cm^3/MPa")
    gap_delay_s: float = _p(0.033, "s", 0.0, 0.2,
                            "pad gap delay of eq 5; calibrated: identified d = 5 at 10 ms")
    leak_m3_per_s_pa: float = _p(3.3e-15, "m^3/(s Pa)", 0.0, 1e-11,
                                 "eq 7: holding leak, time constant Vw/(beta*kleak) = 2 min")
    pv_nonlinear: int = _p(0, "flag", 0, 1,
                           "0: linear P-V as in the paper; 1: add the soft caliper P-V curve")
    pv_soft_volume_m3: float = _p(1.0e-6, "m^3", 0.0, 1e-4,
                                  "nonlinear P-V only: extra volume taken at low pressure")
    pv_soft_pressure_pa: float = _p(1.0e6, "Pa", 1e4, 1e8,
                                    "nonlinear P-V only: pressure scale of that soft volume")


@dataclass(frozen=True)
class ValveParams(_Section):
    """Reducing valve 6: on/off solenoid switched by a 50 Hz PWM carrier (eq 6)."""

    section: ClassVar[str] = "valve"
    discharge_coeff: float = _p(1.0, "m/(s Pa^theta)", 1e-6, 1e3,
                                "Cv: with av gives 17 cm^3/s at 8 MPa, 8->0.1 MPa in 0.8 s")
    orifice_area_m2: float = _p(1.0e-11, "m^2", 1e-14, 1e-6,
                                "av: scale of the orifice law (only Cv*av matters)")
    exponent: float = _p(0.9, "-", 0.3, 1.0, "theta_v about 0.9 from data (docs/model.md §7)")
    pwm_frequency_hz: float = _p(50.0, "Hz", 1.0, 1000.0,
                                 "50 Hz carrier, Tv = 20 ms (docs/model.md §1)")
    coil_time_constant_s: float = _p(2.0e-3, "s", 1e-5, 0.1, "L/R of the solenoid coil")
    pull_in_current: float = _p(0.6, "-", 0.01, 0.99,
                                "fraction of full current that moves the armature: dead zone")
    drop_out_current: float = _p(0.3, "-", 0.0, 0.98,
                                 "fraction below which the spring closes it: saturation")
    open_stroke_s: float = _p(1.5e-3, "s", 1e-5, 0.05, "armature travel time when opening")
    close_stroke_s: float = _p(1.5e-3, "s", 1e-5, 0.05, "armature travel time when closing")
    coil_current_a: float = _p(1.5, "A", 0.0, 20.0, "coil current at full supply, for energy")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.drop_out_current >= self.pull_in_current:
            raise ValueError(
                f"parameter valve.drop_out_current ({self.drop_out_current}) must be below "
                f"valve.pull_in_current ({self.pull_in_current}): a solenoid releases at a "
                "lower current than it pulls in"
            )


@dataclass(frozen=True)
class SensorParams(_Section):
    """Wheel pressure sensor and pedal angle sensor."""

    section: ClassVar[str] = "sensor"
    pressure_rate_hz: float = _p(1000.0, "Hz", 1.0, 1e5, "sampled every plant tick on the bench")
    pressure_noise_mpa: float = _p(0.02, "MPa", 0.0, 5.0,
                                   "standard deviation: tens of kPa, a 25 MPa automotive sensor")
    pressure_resolution_mpa: float = _p(0.0061, "MPa", 0.0, 1.0, "25 MPa range on a 12-bit ADC")
    pressure_offset_mpa: float = _p(0.0, "MPa", -5.0, 5.0, "zero error, 0 for a calibrated sensor")
    pressure_range_mpa: float = _p(25.0, "MPa", 1.0, 100.0, "full-scale output of the sensor")
    pedal_rate_hz: float = _p(100.0, "Hz", 1.0, 1e4,
                              "raw pedal angle sampled at 100 Hz (docs/model.md §9)")
    pedal_resolution_mm: float = _p(0.1, "mm", 0.0, 5.0,
                                    "about 0.1 mm of travel (docs/model.md §9)")
    pedal_noise_mm: float = _p(0.04, "mm", 0.0, 5.0,
                               "noise before quantisation: raw differences ~20 mm/s (Fig 15)")
    pedal_lever_mm: float = _p(60.0, "mm", 1.0, 500.0, "lp of eq 21: travel = pi*lp*angle/180")


@dataclass(frozen=True)
class SolverParams(_Section):
    """Fixed-step integration of the plant."""

    section: ClassVar[str] = "solver"
    plant_dt_s: float = _p(1e-3, "s", 1e-5, 1e-2,
                           "1 kHz plant tick, as the bench loop (docs/model.md §1)")
    substeps: int = _p(4, "-", 1, 1000,
                       "integration substeps per tick: resolves the valve coil and carrier")


_SECTIONS: dict[str, type] = {
    "motor": MotorParams,
    "pump": PumpParams,
    "line": LineParams,
    "wheel": WheelParams,
    "valve": ValveParams,
    "sensor": SensorParams,
    "solver": SolverParams,
}


@dataclass(frozen=True)
class PlantParams:
    """The whole parameter set, one frozen section per subsystem."""

    motor: MotorParams = field(default_factory=MotorParams)
    pump: PumpParams = field(default_factory=PumpParams)
    line: LineParams = field(default_factory=LineParams)
    wheel: WheelParams = field(default_factory=WheelParams)
    valve: ValveParams = field(default_factory=ValveParams)
    sensor: SensorParams = field(default_factory=SensorParams)
    solver: SolverParams = field(default_factory=SolverParams)

    def __post_init__(self) -> None:
        h = self.substep_s
        n_period = 1.0 / self.valve.pwm_frequency_hz / h
        if abs(n_period - round(n_period)) > 1e-6 * n_period:
            raise ValueError(
                f"the valve PWM period 1/valve.pwm_frequency_hz = "
                f"{1 / self.valve.pwm_frequency_hz:g} s must be a whole number of integration "
                f"substeps (solver.plant_dt_s/solver.substeps = {h:g} s); choose a frequency "
                "or substep count that divides it"
            )
        ticks = 1.0 / self.sensor.pressure_rate_hz / self.solver.plant_dt_s
        if ticks < 1.0 - 1e-9 or abs(ticks - round(ticks)) > 1e-6 * ticks:
            raise ValueError(
                f"sensor.pressure_rate_hz = {self.sensor.pressure_rate_hz:g} Hz must divide the "
                f"plant rate 1/solver.plant_dt_s = {1 / self.solver.plant_dt_s:g} Hz"
            )

    @property
    def substep_s(self) -> float:
        """Integration substep in seconds."""
        return self.solver.plant_dt_s / self.solver.substeps

    def replace(self, **sections: dict[str, float]) -> PlantParams:
        """A copy with some values changed: ``p.replace(wheel={"bulk_modulus_pa": 1e8})``."""
        return self._with(sections, source="replace()")

    def _with(self, sections: dict[str, Any], source: str) -> PlantParams:
        new: dict[str, Any] = {}
        for name, values in sections.items():
            if name not in _SECTIONS:
                raise ValueError(
                    f"{source}: unknown parameter section [{name}]; "
                    f"known sections: {', '.join(_SECTIONS)}"
                )
            if not isinstance(values, dict):
                raise ValueError(f"{source}: [{name}] must be a table of name = value")
            cls = _SECTIONS[name]
            known = {f.name for f in dataclasses.fields(cls)}
            for key in values:
                if key not in known:
                    raise ValueError(
                        f"{source}: unknown parameter {name}.{key}; "
                        f"known in [{name}]: {', '.join(sorted(known))}"
                    )
            new[name] = dataclasses.replace(getattr(self, name), **values)
        return dataclasses.replace(self, **new)

    @classmethod
    def from_toml(cls, path: str | Path) -> PlantParams:
        """Load a parameter set; sections and names not given keep their defaults."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ValueError(f"parameter file {path} does not exist") from None
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"parameter file {path} is not valid TOML: {exc}") from None
        except UnicodeDecodeError:
            raise ValueError(f"parameter file {path} is not UTF-8 text; give a TOML file "
                             "(ehb params --write FILE makes one)") from None
        except OSError as exc:
            raise ValueError(f"parameter file {path} cannot be read ({exc.strerror or exc}); "
                             "give a readable TOML file") from None
        try:
            return cls()._with(data, source=str(path))
        except ValueError as exc:
            msg = str(exc)
            raise ValueError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None

    def to_toml(self) -> str:
        """The set as TOML, each value with its unit and reason as a comment."""
        lines = ["# ehb plant parameters (SI units); load with --params FILE", ""]
        for name in _SECTIONS:
            sec = getattr(self, name)
            lines.append(f"[{name}]")
            for f in dataclasses.fields(sec):
                lines.append(f"{f.name} = {getattr(sec, f.name)!r}  "
                             f"# {f.metadata['unit']}: {f.metadata['why']}")
            lines.append("")
        return "\n".join(lines)

    def table(self) -> list[tuple[str, float, str, str]]:
        """Rows ``(section.name, value, unit, reason)`` for documentation."""
        rows = []
        for name in _SECTIONS:
            sec = getattr(self, name)
            for f in dataclasses.fields(sec):
                rows.append((f"{name}.{f.name}", getattr(sec, f.name),
                             f.metadata["unit"], f.metadata["why"]))
        return rows
