"""Shared pieces of the command line: the usage error, parsing helpers, printing."""

from __future__ import annotations

import argparse
import math
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ehb.control.coast import CoastSettings
from ehb.control.gpc import NP_MAX, NP_MIN, NU_MAX, NU_MIN, GPCSettings
from ehb.params import PlantParams
from ehb.sim.controllers import PlantModels
from ehb.sim.maneuvers import Maneuver, make_maneuver

if TYPE_CHECKING:
    from ehb.design.file import ControllerDesign

#: how long ``ehb rcp plant`` runs without ``--duration``
RCP_PLANT_RUN_S = 3600.0


class UsageError(Exception):
    """Bad input from the user: reported with exit status 2."""


def load_params(path: str | None) -> PlantParams:
    if path is None:
        return PlantParams()
    try:
        return PlantParams.from_toml(path)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def load_models_arg(path: str | None) -> PlantModels | None:
    """``--models FILE.toml``: both stages of a model file for the GPC, or ``None``."""
    if path is None:
        return None
    from ehb.sim.model_file import load_plant_models

    try:
        return load_plant_models(path)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def load_design_arg(design: str | None, models: str | None) -> ControllerDesign | None:
    """``--design FILE.toml``: a controller file (``ehb design``) for ``--models``, or ``None``.

    Refused without ``--models`` and with a model file other than the one it
    was designed on (their sha256 differ).
    """
    if design is None:
        return None
    if models is None:
        raise UsageError(f"--design {design} needs --models MODEL.toml: the model file it was "
                         "designed on")
    from ehb.design.file import check_pair, load_design
    from ehb.ident.modelfile import sha256_of

    try:
        d = load_design(design)
        check_pair(d, design, sha256_of(models), models)
    except (OSError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    return d


def gpc_settings_args(args: argparse.Namespace, design: ControllerDesign | None
                      ) -> tuple[GPCSettings | None, GPCSettings | None]:
    """The motor and valve GPC settings of ``--np/--nu/--gamma/--track`` and ``--design``.

    A controller file gives both channels; the flags then change its motor
    channel. ``(None, None)``: the shipped settings.
    """
    changes = {k: v for k, v in (("Np", getattr(args, "np", None)),
                                 ("Nu", getattr(args, "nu", None)),
                                 ("gamma", getattr(args, "gamma", None)),
                                 ("track_ramp_steps", getattr(args, "track", None)))
               if v is not None}
    if design is None and not changes:
        return None, None
    from dataclasses import replace

    from ehb.sim.controllers import MOTOR_GPC

    motor = design.motor if design is not None else MOTOR_GPC
    try:
        motor = replace(motor, **changes)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return motor, design.valve if design is not None else None


def add_coast_stop_arg(p: argparse.ArgumentParser) -> None:
    """``--coast-stop`` and ``--full-rise`` (read by :func:`coast_stop_arg`): the GPC
    ends a step's rise early (``ehb.control.coast``)."""
    p.add_argument("--coast-stop", action="store_true",
                   help="GPCs end a step's rise early, where the pressure still on its way "
                        "lands on the reference (the coast gain comes from the bench record "
                        "or the model file's [pressurize.coast]; docs/model.md, coast stop)")
    p.add_argument("--full-rise", action="store_true",
                   help="the coast stop with the motor at full PWM until the stop, its last "
                        "step shortened to land the coast on the reference (implies "
                        "--coast-stop)")


def coast_stop_arg(args: argparse.Namespace) -> bool | CoastSettings:
    """What ``--coast-stop``/``--full-rise`` ask for, as ``gpc_from_models`` takes it."""
    if getattr(args, "full_rise", False):
        return CoastSettings(full_rise=True)
    return bool(getattr(args, "coast_stop", False))


def add_model_args(parser: argparse.ArgumentParser, models_more: str = "",
                   design_more: str = "") -> None:
    """``--models FILE.toml`` and ``--design FILE.toml`` (read by :func:`load_models_arg`,
    :func:`load_design_arg`); ``*_more`` ends each help for the command at hand."""
    parser.add_argument("--models", metavar="FILE.toml",
                        help="build the GPC on this model file (ehb identify DATA --out "
                             "FILE.toml)" + models_more)
    parser.add_argument("--design", metavar="FILE.toml",
                        help="with --models: the GPC pair's settings from this controller "
                             "file (ehb design MODEL.toml --out FILE.toml)" + design_more)


def simulate_maneuver(name: str | None, reference: str | None, duration_s: float | None,
                      target_mpa: float | None) -> Maneuver:
    """``--maneuver NAME`` or ``--reference FILE.csv`` (``step`` without either)."""
    if reference is None:
        return make_maneuver(name if name is not None else "step", duration_s, target_mpa,
                             require_event=True)
    if name is not None:
        raise UsageError("give either --maneuver or --reference, not both")
    if target_mpa is not None:
        raise UsageError("--target applies to the step maneuver only, not to --reference")
    from ehb.sim.reference_file import read_reference

    try:
        return read_reference(reference, duration_s)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def number(kind: type, lo: float, hi: float, what: str, open_lo: bool = False) -> Any:
    """An argparse type: a ``kind`` (int or float) in [lo, hi] (or (lo, hi])."""
    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            noun = "a whole number" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"expected {noun}, got {text!r}") from None
        low_ok = value > lo if open_lo else value >= lo
        if not (low_ok and value <= hi and math.isfinite(value)):   # also false for NaN
            if hi == math.inf:
                rule = f"be a finite number {'>' if open_lo else '>='} {lo:g}"
            else:
                rule = f"lie in {'(' if open_lo else '['}{lo:g}, {hi:g}]"
            raise argparse.ArgumentTypeError(f"{what} must {rule}, got {text!r}")
        return value
    return parse


positive_float = number(float, 0.0, math.inf, "the value", open_lo=True)
#: ``--seed``: numpy's ``default_rng`` takes any whole number >= 0
seed_arg = number(int, 0, math.inf, "the seed (a whole number)")


def out_dir(path: str | Path, flag: str = "--out") -> Path:
    """The output folder ``path``, created and checked before any work is done."""
    from ehb.io import OutputError, output_dir

    try:
        return output_dir(path, flag)
    except OutputError as exc:
        raise UsageError(str(exc)) from None


def check_logs(**logs: str | None) -> None:
    """Refuse ``--log`` files that are not ``.mf4``, one file for two logs, or a folder
    that cannot be written, before a bench run starts (``check_logs(log=..., ...)``)."""
    from ehb.io import OutputError, output_dir

    seen: dict[Path, str] = {}
    for key, value in logs.items():
        if value is None:
            continue
        flag = "--" + key.replace("_", "-")
        path = Path(value)
        if path.suffix.lower() != ".mf4":
            raise UsageError(f"{flag} {value}: a log is ASAM MDF4; give the file the suffix "
                             ".mf4")
        same = seen.get(path.resolve())
        if same is not None:
            raise UsageError(f"{same} and {flag} name the same file {value}; give each log "
                             "its own file")
        seen[path.resolve()] = flag
        if path.is_dir():
            raise UsageError(f"{flag} {value}: is a folder; give a file name ending in .mf4")
        for parent in path.parents:
            if parent.exists() and not parent.is_dir():
                raise UsageError(f"{flag} {value}: {parent} is a file, so the log cannot be "
                                 "made under it; give another path")
        try:
            output_dir(path.parent, flag)
        except OutputError as exc:
            raise UsageError(f"{flag} {value}: " + str(exc).split(": ", 1)[1]) from None


def print_metrics(maneuver: str, controller: str, metrics: dict[str, object]) -> None:
    print(f"{maneuver} / {controller}")
    for key, value in metrics.items():
        shown = "-" if value is None else (f"{value:.4g}" if isinstance(value, float) else value)
        print(f"  {key:20s} {shown}")


def delay_arg(text: str) -> int | None:
    if text == "auto":
        return None
    return int(number(int, 0, 100, "the delay in samples")(text))


def tail_arg(text: str) -> float | None:
    """``--tail auto|S``: seconds a pressurising record runs on after the motor stops."""
    if text == "auto":
        return None
    return float(number(float, 0.0, 5.0, "the tail in seconds")(text))


nonneg_float = number(float, 0.0, math.inf, "the value")
np_arg = number(int, NP_MIN, NP_MAX, "Np")        # GPCSettings checks the same range
nu_arg = number(int, NU_MIN, NU_MAX, "Nu")
order_arg = number(int, 1, 10, "a model order")


def ranges(numbers: Iterable[int]) -> str:
    """``5, 6, 7, 8, 10, 11, 13`` -> ``"5-8, 10, 11, 13"``: runs of three or more as spans."""
    runs: list[list[int]] = []
    for n in sorted(set(numbers)):
        if runs and n == runs[-1][-1] + 1:
            runs[-1].append(n)
        else:
            runs.append([n])
    parts = [f"{r[0]}-{r[-1]}" if len(r) > 2 else ", ".join(map(str, r)) for r in runs]
    return ", ".join(parts)
