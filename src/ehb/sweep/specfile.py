"""A sweep spec from a TOML file (``--spec``), the command line, or both.

The file holds what the command line's flags say::

    samples = 500
    seed = 0
    design = "lhs"                      # or "sobol"
    maneuvers = ["step", "track"]
    controllers = ["pid-dz", "gpc-dz"]
    duration_s = 2.0                    # optional: every run this long
    base = "my-plant.toml"              # optional: the parameter set to vary
                                        # (relative to this file)
    models = "unit-7.toml"              # optional: the GPC's models for every set
    controller_file = "unit-7-ctrl.toml"  # optional, with models: its settings

    [params]
    "wheel.bulk_modulus_pa" = "uniform:1.0e8:2.0e8"
    motor.resistance_ohm = "normal:0.08:0.008"   # dotted keys work too

Flags given on the command line replace the file's values (``--param`` adds
a parameter or replaces its distribution; ``--maneuver`` and ``--controller``
replace the lists).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ehb.params import PlantParams
from ehb.sweep import DEFAULT_DESIGN, DEFAULT_SEED
from ehb.sweep.modelsource import ModelSource
from ehb.sweep.spec import Axis, Distribution, SweepSpec, param_info, parse_param

KEYS = ("samples", "seed", "design", "maneuvers", "controllers", "duration_s", "base",
        "models", "controller_file", "params")
#: keys naming files, relative to the spec file
PATH_KEYS = ("base", "models", "controller_file")


@dataclass(frozen=True)
class SpecArgs:
    """The command line's part of a spec; ``None`` or empty where not given."""

    params: tuple[str, ...] = ()
    samples: int | None = None
    maneuvers: tuple[str, ...] = ()
    controllers: tuple[str, ...] = ()
    seed: int | None = None
    design: str | None = None
    duration_s: float | None = None
    base: str | None = None
    models: str | None = None
    controller_file: str | None = None


def _flatten(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for k, v in table.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            flat.update(_flatten(v, f"{name}."))
        else:
            flat[name] = v
    return flat


def read_spec_file(path: Path) -> dict[str, Any]:
    """The file's settings, checked for unknown keys and types (ValueError naming the file)."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"spec file {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"spec file {path} is not valid TOML: {exc}") from None
    unknown = sorted(set(data) - set(KEYS))
    if unknown:
        raise ValueError(f"{path}: unknown key {unknown[0]!r}; known: {', '.join(KEYS)}")
    types: dict[str, type | tuple[type, ...]] = {
        "samples": int, "seed": int, "design": str, "duration_s": (int, float), "base": str,
        "models": str, "controller_file": str, "params": dict, "maneuvers": list,
        "controllers": list}
    for k, v in data.items():
        if isinstance(v, bool) or not isinstance(v, types[k]):
            raise ValueError(f"{path}: {k} has the wrong type ({type(v).__name__})")
    params = _flatten(data.get("params", {}))
    for name, text in params.items():
        if not isinstance(text, str):
            raise ValueError(f"{path}: params.{name} must be a string like "
                             "\"uniform:LO:HI\"")
    data["params"] = params
    for k in ("maneuvers", "controllers"):
        if not all(isinstance(x, str) for x in data.get(k, [])):
            raise ValueError(f"{path}: {k} must be a list of names")
    for k in PATH_KEYS:
        if k in data:
            data[k] = str((path.parent / data[k]).resolve())
    return data


def _calibration_files(args: SpecArgs, data: dict[str, Any]
                       ) -> tuple[str | None, str | None, tuple[str, ...]]:
    """The model file and controller file the GPC's calibration comes from, and the
    spec file's keys among ``models``/``controller_file`` that go unused although the
    command line does not name them (a ``--models`` without ``--controller-file``
    drops the spec file's controller file).

    ``--models`` replaces the spec file's model file; a model or controller file
    on the command line replaces its controller file (a controller file belongs
    to the model file it was designed on).
    """
    from_cli = args.models is not None or args.controller_file is not None
    models = args.models if args.models is not None else data.get("models")
    design = args.controller_file if from_cli else data.get("controller_file")
    # the spec file's model file goes only where --models names another; its controller
    # file also where only --models is given
    unused = (("controller_file",) if "controller_file" in data and args.models is not None
              and args.controller_file is None else ())
    return models, design, unused


def unused_spec_files(args: SpecArgs, spec_file: str | None) -> list[str]:
    """A note for each file the spec file names that the command line's files replace
    (the same rule as :func:`build_spec`'s)."""
    if spec_file is None or (args.models is None and args.controller_file is None):
        return []
    data = read_spec_file(Path(spec_file))
    return [f"{spec_file}: {key} = {data[key]} is not used: --models on the command line "
            "replaces the spec file's model file and the controller file designed on it "
            "(give --controller-file for the new model file's)"
            for key in _calibration_files(args, data)[2]]


def build_spec(args: SpecArgs, spec_file: str | None = None) -> SweepSpec:
    """The spec from ``spec_file`` (if any) with ``args`` over it; ValueError naming the fix."""
    data: dict[str, Any] = read_spec_file(Path(spec_file)) if spec_file else {}
    where = f"{spec_file}: " if spec_file else ""
    axes: dict[str, Axis] = {}
    for name, text in data.get("params", {}).items():
        try:
            info = param_info(name)
            axes[name] = Axis(info, Distribution.parse(text, info))
        except ValueError as exc:
            raise ValueError(f"{where}{exc}") from None
    given: set[str] = set()
    for text in args.params:
        axis = parse_param(text)
        if axis.info.name in given:
            raise ValueError(f"--param {axis.info.name} is given twice; give it once")
        given.add(axis.info.name)
        axes[axis.info.name] = axis       # replaces the file's distribution
    samples = args.samples if args.samples is not None else data.get("samples")
    if samples is None:
        if any(a.dist.sampled for a in axes.values()):
            raise ValueError("how many parameter sets? give --samples N (or samples = N "
                             "in the spec file)")
        samples = 1
    base_path = args.base or data.get("base")
    base = PlantParams.from_toml(base_path) if base_path else PlantParams()
    duration = args.duration_s if args.duration_s is not None else data.get("duration_s")
    for flag, value in (("--models", args.models), ("--controller-file", args.controller_file)):
        if value is not None and not value.strip():
            raise ValueError(f"{flag} is empty; give the FILE.toml")
    models_path, design_path, _ = _calibration_files(args, data)
    models = None
    if models_path is not None:
        models = ModelSource.load(models_path, design_path)
    elif design_path is not None:
        raise ValueError(f"--controller-file {design_path} needs --models MODEL.toml: the "
                         "model file it was designed on")
    return SweepSpec(
        axes=tuple(axes.values()), samples=samples,
        maneuvers=tuple(args.maneuvers or data.get("maneuvers", ())),
        controllers=tuple(args.controllers or data.get("controllers", ())),
        seed=args.seed if args.seed is not None else data.get("seed", DEFAULT_SEED),
        design=args.design or data.get("design", DEFAULT_DESIGN),
        duration_s=float(duration) if duration is not None else None, base=base,
        models=models)
