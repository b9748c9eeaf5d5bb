"""Controller files: what ``ehb design MODEL.toml --out controller.toml`` writes.

A controller file holds the settings of the two GPC channels that the design
chose, its cost, and the sha256 of the model file it was designed on, so that
``--models m.toml --design c.toml`` can refuse a pair that do not belong
together. It is TOML with comments; :func:`load_design` reads it back
exactly and names the field of any error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from ehb import __version__
from ehb.control.gpc import GPCSettings
from ehb.control.prediction import PredictionSettings
from ehb.design.search import DesignResult
from ehb.ident.modelfile import ModelFileError
from ehb.io import write_text
from ehb.tomlfile import Reader, loads_toml, read_file_text
from ehb.tomlfile import toml_float as _f
from ehb.tomlfile import toml_str as _s

FORMAT = "ehb-controller"
FORMAT_VERSION = 1
#: the command that writes a controller file (named in the errors)
WRITER = "ehb design MODEL.toml --out FILE.toml"
#: the controller a design file configures
CONTROLLER = "gpc-dz"

_CHANNEL_KEYS = ("Np", "Nu", "gamma", "observer_pole", "observer_order", "hold_start",
                 "floor_mpa", "track_ramp_steps", "track_rate_mpa_s")
#: what a controller file written before the tracking mode's keys reads as (mode off)
_NO_TRACK = GPCSettings()


class DesignFileError(ModelFileError):
    """A controller file that cannot be used; the message names the file and field."""


@dataclass(frozen=True)
class ControllerDesign:
    """A controller file's content.

    ``motor``/``valve`` the GPC channels' settings, ``model_sha256`` the
    model file designed on, ``cost`` the design cost (``ehb design``),
    ``prediction`` the reference prediction (``ehb design --predict``) or None.
    """

    motor: GPCSettings
    valve: GPCSettings
    model_file: str
    model_sha256: str
    cost: float
    controller: str = CONTROLLER
    date: str = ""
    ehb_version: str = __version__
    prediction: PredictionSettings | None = None


def design_of(result: DesignResult, model_file: str, model_sha256: str) -> ControllerDesign:
    """The controller file's content for a design result."""
    now = datetime.now(UTC).replace(microsecond=0).isoformat().replace("+00:00", "Z")
    return ControllerDesign(result.motor, result.valve, model_file, model_sha256,
                            result.best.cost, CONTROLLER, now, __version__,
                            result.chosen_prediction)


def _channel_toml(name: str, s: GPCSettings, what: str) -> list[str]:
    return [f"[{name}]", f"# {what}",
            f"Np = {s.Np}  # prediction horizon, samples",
            f"Nu = {s.Nu}  # control horizon, samples",
            f"gamma = {_f(s.gamma)}  # control weight",
            f"observer_pole = {_f(s.observer_pole)}  # T = (1 - pole z^-1)^order (0: T = 1)",
            f"observer_order = {s.observer_order}",
            f"hold_start = {'true' if s.hold_start else 'false'}  # past input y/K on a restart",
            f"floor_mpa = {_f(s.floor_mpa)}  # log channel: pressures below taken as this",
            f"track_ramp_steps = {s.track_ramp_steps}  # tracking mode: while the reference "
            "moves, two levels this many steps apart (0: off)",
            f"track_rate_mpa_s = {_f(s.track_rate_mpa_s)}  # the reference's rate above which "
            "it moves, MPa/s"]


def design_toml(d: ControllerDesign) -> str:
    """The controller file's text."""
    lines = ["# ehb controller design; use with ehb simulate --models MODEL --design FILE,",
             "# ehb rcp controller / ehb rcp run --models MODEL --design FILE.",
             "# Written by ehb design: the GPC pair's settings for the model file below.",
             f"format = {_s(FORMAT)}",
             f"format_version = {FORMAT_VERSION}",
             f"controller = {_s(d.controller)}  # the eq-40 dead zone with the GPC pair",
             "",
             "[design]",
             f"model_file = {_s(d.model_file)}  # the model file designed on",
             f"model_sha256 = {_s(d.model_sha256)}  # its sha256: --models must match",
             f"cost = {_f(d.cost)}  # design cost (0.5 mean + 0.5 worst over the "
             "uncertainty set; docs/design.md)",
             f"date = {_s(d.date)}  # when it was designed (UTC)",
             f"ehb_version = {_s(d.ehb_version)}",
             "",
             *_channel_toml("motor", d.motor, "the pressurising channel (motor), on eq 17's "
                                              "model"),
             "",
             *_channel_toml("valve", d.valve, "the depressurising channel (valve 6), on eq 18's "
                                              "log model")]
    if d.prediction is not None:
        p = d.prediction
        lines += ["", "[prediction]",
                  "# the reference predicted from its own rate (docs/model.md, reference "
                  "prediction)",
                  f"window = {p.window}  # first differences the rate's median is taken of",
                  f"lead_s = {_f(p.lead_s)}  # the dead zone judges the reference this far "
                  "ahead, s",
                  f"max_rate_mpa_s = {_f(p.max_rate_mpa_s)}  # the rate is clipped to this",
                  f"horizon_s = {_f(p.horizon_s)}  # the GPC extrapolates the ramp this far, s"]
    return "\n".join(lines) + "\n"


def write_design(path: str | Path, d: ControllerDesign) -> Path:
    """Write ``d`` to ``path`` atomically (whole or not at all)."""
    return write_text(Path(path), design_toml(d))


def _channel(r: Reader) -> GPCSettings:
    r.unknown(set(_CHANNEL_KEYS))
    hold = r.get("hold_start")
    if not isinstance(hold, bool):
        raise r.fail("hold_start", f"must be true or false, got {hold!r}")
    try:
        track_n = (r.integer("track_ramp_steps") if "track_ramp_steps" in r.table
                   else _NO_TRACK.track_ramp_steps)
        track_rate = (r.number("track_rate_mpa_s") if "track_rate_mpa_s" in r.table
                      else _NO_TRACK.track_rate_mpa_s)
        return GPCSettings(Np=r.integer("Np", 1), Nu=r.integer("Nu", 1), gamma=r.number("gamma"),
                           observer_pole=r.number("observer_pole"),
                           observer_order=r.integer("observer_order", 1), hold_start=hold,
                           floor_mpa=r.number("floor_mpa"), track_ramp_steps=track_n,
                           track_rate_mpa_s=track_rate)
    except ValueError as exc:
        if isinstance(exc, ModelFileError):
            raise
        raise DesignFileError(f"{r.path}: [{r.where}] {exc}") from None


def load_design(path: str | Path) -> ControllerDesign:
    """Read a controller file written by ``ehb design``.

    Raises
    ------
    DesignFileError
        For a missing file, bad TOML, another format, a missing or ill-typed
        field or settings the GPC refuses; the message names file and field.
    """
    path = Path(path)
    return parse_design(read_file_text(path, "controller file", DesignFileError, WRITER), path)


def parse_design(text: str, path: str | Path = "<controller file>") -> ControllerDesign:
    """A controller file's text (``design_toml``) read back; ``path`` names it in errors."""
    path = Path(path)
    data = loads_toml(text, path, DesignFileError, WRITER)
    top = Reader(path, data, "", DesignFileError, WRITER)
    fmt = data.get("format")
    if fmt != FORMAT:
        hint = (" (that is a model file: it goes to --models)" if fmt == "ehb-models" else "")
        raise DesignFileError(f"{path}: format is {fmt!r}, not {FORMAT!r}: not an ehb "
                              f"controller file{hint}")
    if top.integer("format_version") != FORMAT_VERSION:
        raise DesignFileError(f"{path}: format_version = {data['format_version']} is not "
                              f"{FORMAT_VERSION}, the version this ehb reads")
    top.unknown({"format", "format_version", "controller", "design", "motor", "valve",
                 "prediction"})
    if top.string("controller") != CONTROLLER:
        raise DesignFileError(f"{path}: controller = {data['controller']!r}; ehb design "
                              f"writes {CONTROLLER!r} files only")
    dr = top.sub("design")
    dr.unknown({"model_file", "model_sha256", "cost", "date", "ehb_version"})
    sha = dr.string("model_sha256")
    if len(sha) != 64 or any(c not in "0123456789abcdef" for c in sha):
        raise DesignFileError(f"{path}: design.model_sha256 must be 64 lower-case hex digits, "
                              f"got {sha!r}")
    cost = dr.number("cost")
    if not math.isfinite(cost):
        raise DesignFileError(f"{path}: design.cost must be finite")
    prediction = _prediction(top.sub("prediction")) if "prediction" in data else None
    return ControllerDesign(_channel(top.sub("motor")), _channel(top.sub("valve")),
                            dr.string("model_file"), sha, cost, CONTROLLER, dr.string("date"),
                            dr.string("ehb_version"), prediction)


def _prediction(r: Reader) -> PredictionSettings:
    r.unknown({"window", "lead_s", "max_rate_mpa_s", "horizon_s"})
    try:
        return PredictionSettings(window=r.integer("window", 1), lead_s=r.number("lead_s"),
                                  max_rate_mpa_s=r.number("max_rate_mpa_s"),
                                  horizon_s=r.number("horizon_s"))
    except ValueError as exc:
        if isinstance(exc, ModelFileError):
            raise
        raise DesignFileError(f"{r.path}: [{r.where}] {exc}") from None


def check_pair(design: ControllerDesign, design_path: str | Path, model_sha256: str,
               model_path: str | Path) -> None:
    """Refuse a controller file used with another model file than it was designed on."""
    if design.model_sha256 != model_sha256:
        raise DesignFileError(
            f"{design_path} was designed on a model file with sha256 "
            f"{design.model_sha256[:12]}... ({design.model_file}), but --models {model_path} "
            f"has {model_sha256[:12]}...: run ehb design {model_path} --out FILE.toml")
