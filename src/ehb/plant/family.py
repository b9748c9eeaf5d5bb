"""A family of plants: seeded variants that differ as real units do.

Each variant is a :class:`~ehb.params.PlantParams` drawn from a
:class:`FamilySpec`: uniform draws in stated ranges, and laws that turn a
fluid temperature into the parameters it acts on. The variants differ in
structure, not only in scale: a caliper with a linear P-V law or one soft at
low pressure (pad gap), the valve's orifice law from laminar (exponent 1) to
turbulent (0.5), the motor's breakaway above its running friction.

Temperature ``T`` (deg C; the defaults are a unit at ``T0`` = 20 deg C) acts on:

* **viscosity** of the brake fluid, by Walther's equation (ASTM D341)
  ``log10 log10(nu + 0.7) = A - B log10(T + 273.15)`` (nu in mm^2/s), through
  a typical DOT 4 fluid's 1400 mm^2/s at -40 deg C and 2.0 mm^2/s at
  100 deg C (FMVSS 116 S5.1.3 allows at most 1800 and at least 1.5). The
  laminar line resistances grow with it (Hagen-Poiseuille, ``R ~ mu``):
  ``RT, RH -> RT, RH * nu(T)/nu(T0)``; the laminar gap leaks of the pump and
  the wheel seals shrink (``k ~ 1/mu``). Valve 6's orifice law is left to its
  own exponent (below). nu(-30)/nu(20) = 28.7, nu(80)/nu(20) = 0.19.
* **bulk modulus**: the wheel's effective modulus is the caliper's mechanical
  compliance in series with the fluid's, ``1/beta = 1/beta_mech + 1/beta_f(T)``
  with ``beta_f(T) = beta_f0 exp(-k_beta (T - T0))``, ``beta_f0`` = 1.7 GPa
  and ``k_beta`` = 0.006 /K (glycol-ether fluids: the secant bulk modulus of a
  hydraulic liquid falls by about 0.4-0.7 % per K; Totten, *Handbook of
  Hydraulic Fluid Technology*, ch. 4), ``beta_mech`` chosen so that the
  default 150 MPa holds at ``T0``. The fluid is the stiff part, so -30..80 deg C
  moves the effective modulus by only +2 .. -4 %.

The valve's orifice law ``Q = Cv av pH^theta`` (eq 6) with another exponent
``theta'`` keeps the flow at ``P_ORIFICE_REF_PA`` (8 MPa, the bench's release
start) and scales it by ``orifice_flow_scale``:
``Cv' = Cv * scale * P_ref^(theta - theta')``.

Seeds: design and evaluation variants come from separate streams, named by
``split`` (``"design"`` for anything that tunes, ``"eval"`` for anything that
judges): variant ``i`` of split ``s`` is drawn with
``numpy.random.default_rng([SPLITS[s], i])``, so no evaluation variant is ever
a design variant.

Symbols: ``T`` fluid temperature (deg C), ``nu`` kinematic viscosity (mm^2/s),
``beta`` bulk modulus (Pa), ``theta`` orifice exponent, ``Rm``/``Jm``/``Cemf``
motor resistance (ohm), inertia (kg m^2), EMF constant (V s/rad).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ehb.params import PlantParams

#: the temperature the default parameters describe (deg C)
T0_C = 20.0
#: Walther's equation through two points of a typical DOT 4 fluid: (deg C, mm^2/s)
VISCOSITY_POINTS = ((-40.0, 1400.0), (100.0, 2.0))
#: the fluid's own bulk modulus at T0 (Pa) and its temperature coefficient (1/K)
BETA_FLUID_T0_PA = 1.7e9
K_BETA_PER_K = 0.006
#: the pressure at which a changed orifice exponent keeps the flow (Pa)
P_ORIFICE_REF_PA = 8.0e6
#: split name -> first word of the seed (design and evaluation never share a stream)
SPLITS = {"design": 1, "eval": 2}


def _walther_ab() -> tuple[float, float]:
    (t1, n1), (t2, n2) = VISCOSITY_POINTS
    y1, y2 = (math.log10(math.log10(n + 0.7)) for n in (n1, n2))
    x1, x2 = (math.log10(t + 273.15) for t in (t1, t2))
    b = (y1 - y2) / (x2 - x1)
    return y1 + b * x1, b


_WALTHER_A, _WALTHER_B = _walther_ab()


def viscosity_mm2_s(t_c: float) -> float:
    """Kinematic viscosity of the brake fluid at ``t_c`` (Walther, ASTM D341)."""
    return float(10.0 ** (10.0 ** (_WALTHER_A - _WALTHER_B * math.log10(t_c + 273.15))) - 0.7)


def viscosity_ratio(t_c: float) -> float:
    """``nu(T)/nu(T0)``: exactly 1 at ``T0``."""
    return viscosity_mm2_s(t_c) / viscosity_mm2_s(T0_C)


def bulk_modulus_ratio(t_c: float, beta_t0_pa: float) -> float:
    """``beta(T)/beta(T0)`` of the effective wheel modulus: exactly 1 at ``T0``.

    ``1/beta = 1/beta_mech + 1/beta_f(T)``, ``beta_f = beta_f0 exp(-k (T - T0))``.
    """
    inv_mech = 1.0 / beta_t0_pa - 1.0 / BETA_FLUID_T0_PA
    def beta(t: float) -> float:
        return 1.0 / (inv_mech + 1.0 / (BETA_FLUID_T0_PA * math.exp(-K_BETA_PER_K * (t - T0_C))))
    return beta(t_c) / beta(T0_C)


Range = tuple[float, float]


def _r(lo: float, hi: float, unit: str, bounds: Range) -> Range:
    return field(default=(lo, hi), metadata={"unit": unit, "bounds": bounds})


@dataclass(frozen=True)
class FamilySpec:
    """The ranges a family draws from (uniform; ``(x, x)`` holds ``x``).

    Scales multiply the default parameter; the others replace it.
    ``pv_soft_probability`` is the share of variants with the soft caliper P-V
    law (docs/model.md §5).
    """

    temperature_c: Range = _r(T0_C, T0_C, "deg C", (-40.0, 120.0))
    tube_delay_s: Range = _r(0.015, 0.015, "s", (0.0, 0.1))
    gap_delay_s: Range = _r(0.033, 0.033, "s", (0.0, 0.1))
    motor_resistance_scale: Range = _r(1.0, 1.0, "-", (0.5, 2.0))
    motor_inertia_scale: Range = _r(1.0, 1.0, "-", (0.5, 2.0))
    motor_emf_scale: Range = _r(1.0, 1.0, "-", (0.5, 2.0))
    supply_voltage_v: Range = _r(12.0, 12.0, "V", (9.0, 16.0))
    breakaway_scale: Range = _r(1.0, 1.0, "-", (0.5, 2.0))
    coulomb_scale: Range = _r(1.0, 1.0, "-", (0.5, 2.0))
    orifice_exponent: Range = _r(0.9, 0.9, "-", (0.5, 1.0))
    orifice_flow_scale: Range = _r(1.0, 1.0, "-", (0.5, 2.0))
    pv_soft_probability: float = 0.0
    pv_soft_volume_m3: Range = _r(1.0e-6, 1.0e-6, "m^3", (0.0, 5e-6))
    pv_soft_pressure_pa: Range = _r(1.0e6, 1.0e6, "Pa", (1e5, 5e6))
    sensor_offset_mpa: Range = _r(0.0, 0.0, "MPa", (-0.5, 0.5))
    sensor_noise_mpa: Range = _r(0.02, 0.02, "MPa", (0.0, 0.2))

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "pv_soft_probability":
                if not 0.0 <= value <= 1.0:
                    raise ValueError(f"family pv_soft_probability = {value!r} must lie in "
                                     "[0, 1]")
                continue
            lo, hi = value
            blo, bhi = f.metadata["bounds"]
            if not (math.isfinite(lo) and math.isfinite(hi) and blo <= lo <= hi <= bhi):
                raise ValueError(f"family range {f.name} = ({lo!r}, {hi!r}) must satisfy "
                                 f"{blo:g} <= low <= high <= {bhi:g} {f.metadata['unit']}")

    def ranges(self) -> list[tuple[str, Range, str]]:
        """``(name, (lo, hi), unit)`` of every range, in draw order."""
        return [(f.name, getattr(self, f.name), f.metadata["unit"])
                for f in dataclasses.fields(self) if f.name != "pv_soft_probability"]


#: the presets: ``nominal`` is the default plant; ``wide`` spans the spread of real units
FAMILIES: dict[str, FamilySpec] = {
    "nominal": FamilySpec(),
    "wide": FamilySpec(
        temperature_c=(-30.0, 80.0),
        tube_delay_s=(0.015, 0.045),
        gap_delay_s=(0.015, 0.045),
        motor_resistance_scale=(0.7, 1.3),
        motor_inertia_scale=(0.7, 1.3),
        motor_emf_scale=(0.7, 1.3),
        supply_voltage_v=(10.5, 14.5),
        breakaway_scale=(0.8, 1.3),
        coulomb_scale=(0.8, 1.2),
        orifice_exponent=(0.5, 1.0),
        orifice_flow_scale=(0.8, 1.25),
        pv_soft_probability=0.5,
        pv_soft_volume_m3=(0.5e-6, 2.0e-6),
        pv_soft_pressure_pa=(0.5e6, 2.0e6),
        sensor_offset_mpa=(-0.1, 0.1),
        sensor_noise_mpa=(0.005, 0.04),
    ),
}


@dataclass(frozen=True)
class Variant:
    """One drawn plant: where it came from, what was drawn, and its parameters."""

    family: str
    split: str
    index: int
    draws: dict[str, float]
    params: PlantParams

    def header(self) -> str:
        """TOML comment lines naming the variant and its draws."""
        lines = [f"# variant {self.index} of the {self.family!r} family, {self.split!r} split "
                 f"(ehb.plant.family.variant({self.family!r}, {self.index}, "
                 f"split={self.split!r}))"]
        lines += [f"#   {k} = {v!r}" for k, v in self.draws.items()]
        return "\n".join(lines) + "\n"


def params_for(spec_draws: dict[str, float], base: PlantParams | None = None) -> PlantParams:
    """The parameter set for one set of draws (the laws of the module docstring)."""
    p = base if base is not None else PlantParams()
    d = spec_draws
    t = d["temperature_c"]
    visc = viscosity_ratio(t)
    m, w, ln, pu, v = p.motor, p.wheel, p.line, p.pump, p.valve
    breakaway = m.breakaway_torque_nm * d["breakaway_scale"]
    coulomb = min(m.coulomb_friction_nm * d["coulomb_scale"], breakaway)   # static >= running
    theta = d["orifice_exponent"]
    # Cv' = Cv * scale * P_ref^(theta - theta'): the same flow at P_ref   (eq 6)
    cv = v.discharge_coeff * d["orifice_flow_scale"] * P_ORIFICE_REF_PA ** (v.exponent - theta)
    return p.replace(
        motor={"resistance_ohm": m.resistance_ohm * d["motor_resistance_scale"],
               "inertia_kgm2": m.inertia_kgm2 * d["motor_inertia_scale"],
               "emf_constant_vs": m.emf_constant_vs * d["motor_emf_scale"],
               "supply_voltage_v": d["supply_voltage_v"],
               "breakaway_torque_nm": breakaway, "coulomb_friction_nm": coulomb},
        # R ~ mu (laminar, Hagen-Poiseuille); gap leaks k ~ 1/mu
        line={"tube_resistance_pa_s_per_m3": ln.tube_resistance_pa_s_per_m3 * visc,
              "hose_resistance_pa_s_per_m3": ln.hose_resistance_pa_s_per_m3 * visc,
              "tube_delay_s": d["tube_delay_s"]},
        pump={"leak_m3_per_s_pa": pu.leak_m3_per_s_pa / visc},
        wheel={"bulk_modulus_pa": w.bulk_modulus_pa * bulk_modulus_ratio(t, w.bulk_modulus_pa),
               "leak_m3_per_s_pa": w.leak_m3_per_s_pa / visc,
               "gap_delay_s": d["gap_delay_s"],
               "pv_nonlinear": int(d["pv_nonlinear"]),
               "pv_soft_volume_m3": d["pv_soft_volume_m3"],
               "pv_soft_pressure_pa": d["pv_soft_pressure_pa"]},
        valve={"exponent": theta, "discharge_coeff": cv},
        sensor={"pressure_offset_mpa": d["sensor_offset_mpa"],
                "pressure_noise_mpa": d["sensor_noise_mpa"]},
    )


def _spec(name: str) -> FamilySpec:
    if name not in FAMILIES:
        raise ValueError(f"unknown plant family {name!r}; known: {', '.join(FAMILIES)}")
    return FAMILIES[name]


def _split_key(split: str) -> int:
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}: use 'design' for variants that tune "
                         "and 'eval' for variants that judge")
    return SPLITS[split]


def variant(name: str, index: int, split: str = "design") -> Variant:
    """Variant ``index`` (0, 1, ...) of family ``name`` in ``split``."""
    spec = _spec(name)
    key = _split_key(split)
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or index < 0:
        raise ValueError(f"variant index must be a whole number >= 0, got {index!r}")
    rng = np.random.default_rng([key, int(index)])
    draws: dict[str, float] = {}
    for fname, (lo, hi), _ in spec.ranges():
        u = float(rng.random())
        draws[fname] = lo if hi == lo else lo + (hi - lo) * u
    draws["pv_nonlinear"] = float(rng.random() < spec.pv_soft_probability)
    return Variant(name, split, int(index), draws, params_for(draws))


def sample(name: str, k: int, split: str = "design") -> list[Variant]:
    """Variants 0 .. ``k - 1`` of family ``name`` in ``split``.

    Examples
    --------
    >>> [v.params == PlantParams() for v in sample("nominal", 2)]
    [True, True]
    >>> sample("wide", 3, split="eval")[0].split
    'eval'
    """
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
        raise ValueError(f"the number of variants must be a whole number >= 0, got {k!r}")
    return [variant(name, i, split) for i in range(int(k))]
