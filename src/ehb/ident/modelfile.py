"""Model files: what ``ehb identify`` found, as commented TOML that reads back exactly.

A model file holds one or both identified stages (docs/model.md §11-12):

* ``[pressurize]``: ``A(z^-1) y(k) = B(z^-1) u(k-1-d)`` at 10 ms (eq 17), its
  motor map ``u = f_m(v)`` (eq 9) in ``[pressurize.input_map]``;
* ``[depressurize]``: ``(1 - z^-1) ln y(k) = b uv(k-1-d)`` at 20 ms (eq 18), its
  valve map ``uv = f_v(v)`` in ``[depressurize.input_map]``;
* ``[pressurize.output_map]`` (when identification took one, docs/model.md §26):
  the Wiener map ``z = g(y) = y + a psi (1 - exp(-y/psi))``; eq 17 is then in
  ``z``. Without the table the stage is linear in ``y``, as in the paper;
* ``[pressurize.coast]`` (when the record held enough motor stops, docs/model.md
  §28): the coast gain ``gain`` of ``ehb.ident.coast`` and the ``stops`` and
  per-stop ratios (``ratio_min``, ``ratio_max``) it rests on;

each with its fit, the records it was estimated and judged on and the
estimator, and one ``[provenance]`` table: the record's file name, its sha256,
its sample rate, the date and the ehb version. Floats are written with
``repr``, so :func:`load_models` gives back the identified model to the last bit.

Symbols: ``a`` A's coefficients after the leading 1, ``b`` B's after the
delay, ``d`` (``delay_samples``) the dead time beyond the one sample of
``u(k-1)``, ``ts_s`` the sample time in s, ``v``/``u`` the map's breakpoints
(PWM duty, linearised input).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from ehb import __version__
from ehb.ident.coast import CoastGain, coast_lines, read_coast
from ehb.ident.data import Dataset
from ehb.ident.identify import DEPRESSURIZE_TS_S, METHODS, PRESSURIZE_TS_S, StageResult
from ehb.ident.zero import SensorZero, read_zero, zero_lines
from ehb.io import write_text
from ehb.lti import ARXModel
from ehb.maps import InputMap, OutputMap
from ehb.tomlfile import FileFormatError, Reader, loads_toml, read_file_text
from ehb.tomlfile import toml_float as _f
from ehb.tomlfile import toml_floats as _floats
from ehb.tomlfile import toml_str as _s

FORMAT = "ehb-models"
FORMAT_VERSION = 1
#: the command that writes a model file (named in the errors)
WRITER = "ehb identify DATA --out FILE.toml"
STAGES = ("pressurize", "depressurize")
#: each stage's sample time: the interval of the GPC channel that uses it (docs/model.md §1)
STAGE_TS_S = {"pressurize": PRESSURIZE_TS_S, "depressurize": DEPRESSURIZE_TS_S}
MAP_NAMES = {"pressurize": "motor map", "depressurize": "valve map"}


class ModelFileError(FileFormatError):
    """A model file that cannot be used: names the file, the field and the fix."""


@dataclass(frozen=True)
class Provenance:
    """Where a model came from: the record (name, sha256, sample rate), when, which ehb."""

    source: str
    source_sha256: str
    sample_rate_hz: float
    date: str
    ehb_version: str


@dataclass(frozen=True)
class StageModel:
    """One identified stage as a model file holds it.

    Attributes
    ----------
    stage : str
        ``"pressurize"`` or ``"depressurize"``.
    model : ARXModel
        The polynomials, delay and sample time.
    input_map : InputMap or None
        The stage's Hammerstein map; ``None`` when identified with ``linear_input``.
    fit_percent : float
        MATLAB ``compare``'s fit of the free-run model, in %.
    fit_data : str
        ``"validation"`` (records held out from estimation) or ``"estimation"``.
    n_records : int
        How many records the stage's data held.
    fit_records : tuple of int
        Indices (0-based, in time order) of the records the fit is on.
    method : str
        The estimator: ``"ls"`` or ``"rls"``.
    output_map : OutputMap or None
        The pressurising stage's output map (``None``: linear in the pressure).
    fit_percent_linear : float or None
        With an output map: the fit of the linear stage it beat, in %.
    tail_s : float
        How long the pressurising records ran on after the motor stopped (s;
        docs/model.md §27); 0: the paper's records.
    coast : CoastGain or None
        The pressurising stage's coast gain (docs/model.md §28); ``None``: not
        measured.
    sensor_zero : SensorZero or None
        The pressure sensor at the record's first rest (docs/model.md §29);
        ``None``: not measured.
    """

    stage: str
    model: ARXModel
    input_map: InputMap | None
    fit_percent: float
    fit_data: str
    n_records: int
    fit_records: tuple[int, ...]
    method: str
    output_map: OutputMap | None = None
    fit_percent_linear: float | None = None
    tail_s: float = 0.0
    coast: CoastGain | None = None
    sensor_zero: SensorZero | None = None

    @classmethod
    def from_result(cls, res: StageResult) -> StageModel:
        return cls(res.stage, res.model, res.input_map, res.fit_percent, res.fit_data,
                   len(res.records), tuple(int(i) for i in res.validation), res.method,
                   res.output_map, res.fit_percent_linear, res.tail_s, res.coast,
                   res.sensor_zero)


@dataclass(frozen=True)
class ModelFile:
    """A model file's content: the stages it holds and where they came from."""

    stages: dict[str, StageModel]
    provenance: Provenance

    @property
    def pressurize(self) -> StageModel | None:
        return self.stages.get("pressurize")

    @property
    def depressurize(self) -> StageModel | None:
        return self.stages.get("depressurize")


def sha256_of(path: str | Path) -> str:
    """The file's sha256 as 64 hex digits."""
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def dataset_sha256(ds: Dataset) -> str:
    """sha256 of a record held in memory: its four signals as float64 bytes, in order."""
    h = hashlib.sha256()
    for x in (ds.t, ds.motor_pwm, ds.valve_pwm, ds.pressure):
        h.update(np.ascontiguousarray(x, dtype="<f8").tobytes())
    return h.hexdigest()


def provenance_of(path: str | Path | None, sample_rate_hz: float, *,
                  source: str | None = None, sha256: str | None = None) -> Provenance:
    """Provenance for a record file (its name and sha256), or for ``source`` given in words."""
    if path is not None:
        source, sha256 = Path(path).name, sha256_of(path)
    if source is None or sha256 is None:
        raise ValueError("provenance needs a record file, or both source and sha256")
    now = datetime.now(UTC).replace(microsecond=0).isoformat().replace("+00:00", "Z")
    # 9 digits: 1 / median(dt) of a 1 kHz record is 999.9999999996661
    return Provenance(source, sha256, float(f"{sample_rate_hz:.9g}"), now, __version__)


# ---------------------------------------------------------------- writing

_EQUATION = {
    "pressurize": ["# A(z^-1) y(k) = B(z^-1) u(k-1-d), u = f_m(motor_pwm)   (eq 17)",
                   "# y wheel pressure in MPa; docs/model.md §11"],
    "depressurize": ["# (1 - z^-1) ln y(k) = b uv(k-1-d), uv = f_v(valve_pwm)   (eq 18)",
                     "# y wheel pressure in MPa, A = 1 - z^-1 is fixed; docs/model.md §11"],
}


def _stage_toml(sm: StageModel) -> list[str]:
    m = sm.model
    lines = [f"[{sm.stage}]", *_EQUATION[sm.stage],
             f"a = {_floats(m.a)}  # A's coefficients after the leading 1",
             f"b = {_floats(m.b)}  # B's coefficients after the delay",
             f"delay_samples = {m.delay_samples}  # d: dead time beyond the one sample of "
             f"u(k-1), {m.delay_samples * m.ts_s:.3f} s",
             f"ts_s = {_f(m.ts_s)}  # sample time, s",
             f"fit_percent = {_f(sm.fit_percent)}  # free-run fit (MATLAB compare), %",
             f"fit_data = {_s(sm.fit_data)}  # the fit is on validation (held-out) or "
             "estimation records",
             f"n_records = {sm.n_records}  # records of this stage found in the data",
             "fit_records = [" + ", ".join(str(i) for i in sm.fit_records) + "]  # the records "
             "(0-based, in time order) the fit is on",
             f"method = {_s(sm.method)}  # estimator: ls (batch least squares) or rls (eqs 15-16)",
             f"linear_input = {'true' if sm.input_map is None else 'false'}  # true: the PWM "
             "columns were taken as linearised inputs, no input_map"]
    if sm.tail_s > 0.0:
        lines.append(f"tail_s = {_f(sm.tail_s)}  # the records ran on this long after the "
                     "motor stopped, s (docs/model.md §27)")
    if sm.input_map is not None:
        what = "motor" if sm.stage == "pressurize" else "valve"
        lines += ["", f"[{sm.stage}.input_map]",
                  f"# the {what} map u = f(v) (eq 9): piecewise linear through (v[i], u[i])",
                  f"v = {_floats(sm.input_map.v)}  # PWM duty",
                  f"u = {_floats(sm.input_map.u)}  # linearised input"]
    g = sm.output_map
    if g is not None:
        lines += ["", f"[{sm.stage}.output_map]",
                  "# the Wiener output map z = g(y) = y + a psi (1 - exp(-y/psi)): A, B above",
                  "# are in z; docs/model.md §26",
                  f"a = {_f(g.a)}  # low-pressure compliance, a multiple of the high-pressure one",
                  f"psi_mpa = {_f(g.psi_mpa)}  # the pressure over which it fades, MPa"]
        if sm.fit_percent_linear is not None:
            lines.append(f"fit_percent_linear = {_f(sm.fit_percent_linear)}  # the fit "
                         "without the map, %")
    if sm.coast is not None:
        lines += coast_lines(sm.stage, sm.coast)
    if sm.sensor_zero is not None:
        lines += zero_lines(sm.stage, sm.sensor_zero)
    return lines


def models_toml(mf: ModelFile) -> str:
    """The model file's text."""
    if not mf.stages:
        raise ValueError("a model file needs at least one stage")
    pv = mf.provenance
    stages = [s for s in STAGES if s in mf.stages]
    lines = ["# ehb identified models; use with ehb simulate --models FILE,",
             "# ehb rcp controller --models FILE, ehb rcp run --models FILE.",
             "# Written by ehb identify: edit only with care (the controllers trust it).",
             f"format = {_s(FORMAT)}",
             f"format_version = {FORMAT_VERSION}",
             "stages = [" + ", ".join(_s(s) for s in stages) + "]  # the stage tables below",
             "",
             "[provenance]",
             f"source = {_s(pv.source)}  # the record identified",
             f"source_sha256 = {_s(pv.source_sha256)}  # sha256 of that file",
             f"sample_rate_hz = {_f(pv.sample_rate_hz)}  # the record's sample rate, Hz",
             f"date = {_s(pv.date)}  # when it was identified (UTC)",
             f"ehb_version = {_s(pv.ehb_version)}"]
    for s in stages:
        lines += ["", *_stage_toml(mf.stages[s])]
    return "\n".join(lines) + "\n"


def write_models(path: str | Path, mf: ModelFile) -> Path:
    """Write ``mf`` to ``path`` atomically (whole or not at all)."""
    return write_text(Path(path), models_toml(mf))


def model_file_from_results(results: list[StageResult], provenance: Provenance) -> ModelFile:
    """The identified stages (``identify_pressurize``/``identify_depressurize``) as a file."""
    return ModelFile({r.stage: StageModel.from_result(r) for r in results}, provenance)


# ---------------------------------------------------------------- reading

_STAGE_KEYS = {"a", "b", "delay_samples", "ts_s", "fit_percent", "fit_data", "n_records",
               "fit_records", "method", "linear_input", "input_map", "output_map", "tail_s",
               "coast", "sensor_zero"}


def _read_stage(r: Reader, stage: str) -> StageModel:
    r.unknown(_STAGE_KEYS)
    a, b = r.floats("a", min_len=0), r.floats("b")
    d, ts = r.integer("delay_samples"), r.number("ts_s")
    if ts != STAGE_TS_S[stage]:
        raise r.fail("ts_s", f"= {ts!r} s does not match the {stage} stage's "
                             f"{STAGE_TS_S[stage]!r} s (its controller's interval)")
    if stage == "depressurize" and (a.tolist() != [-1.0] or b.size != 1):
        raise r.fail("a", "and b do not match eq 18: the release model has a = [-1.0] and "
                          "one b coefficient")
    if stage == "pressurize" and a.size < 1:
        raise r.fail("a", "must hold at least one coefficient (A of order >= 1)")
    fit_data = r.string("fit_data")
    if fit_data not in ("validation", "estimation"):
        raise r.fail("fit_data", f"must be 'validation' or 'estimation', got {fit_data!r}")
    n = r.integer("n_records", lo=1)
    fit_records = r.ints("fit_records")
    if not fit_records or max(fit_records) >= n:
        raise r.fail("fit_records", f"must name records among the n_records = {n}, "
                                    f"got {list(fit_records)}")
    method = r.string("method")
    if method not in METHODS:
        raise r.fail("method", f"must be one of {', '.join(METHODS)}, got {method!r}")
    fmap = None
    linear = r.get("linear_input")
    if not isinstance(linear, bool):
        raise r.fail("linear_input", f"must be true or false, got {linear!r}")
    if linear and "input_map" in r.table:
        raise r.fail("input_map", "is given although linear_input = true")
    if not linear:
        mr = r.sub("input_map")
        mr.unknown({"v", "u"})
        v, u = mr.floats("v", min_len=2), mr.floats("u", min_len=2)
        if v.size != u.size:
            raise mr.fail("u", f"has {u.size} breakpoints, v has {v.size}: they must pair up")
        try:
            fmap = InputMap(v, u, name=MAP_NAMES[stage])
        except ValueError as exc:
            raise mr.fail("v", f"and u are not a valid map: {exc}") from None
    try:
        model = ARXModel(a, b, d, ts)
    except ValueError as exc:
        raise r.fail("a", f"and b are not a valid model: {exc}") from None
    omap, fit_linear = None, None
    if "output_map" in r.table:
        if stage != "pressurize":
            raise r.fail("output_map", "belongs to the pressurising stage only (the release "
                                       "model of eq 18 works on ln y)")
        orr = r.sub("output_map")
        orr.unknown({"a", "psi_mpa", "fit_percent_linear"})
        try:
            omap = OutputMap(orr.number("a"), orr.number("psi_mpa"))
        except ValueError as exc:
            raise orr.fail("a", f"and psi_mpa are not a valid output map: {exc}") from None
        if "fit_percent_linear" in orr.table:
            fit_linear = orr.number("fit_percent_linear")
    tail = 0.0
    if "tail_s" in r.table:
        if stage != "pressurize":
            raise r.fail("tail_s", "belongs to the pressurising stage only")
        tail = r.number("tail_s")
        if not 0.0 <= tail <= 5.0:
            raise r.fail("tail_s", f"must lie in [0, 5] s, got {tail!r}")
    coast = None
    if "coast" in r.table:
        if stage != "pressurize":
            raise r.fail("coast", "belongs to the pressurising stage only")
        coast = read_coast(r.sub("coast"))
    zero = None
    if "sensor_zero" in r.table:
        if stage != "pressurize":
            raise r.fail("sensor_zero", "belongs to the pressurising stage only")
        zero = read_zero(r.sub("sensor_zero"))
    return StageModel(stage, model, fmap, r.number("fit_percent"), fit_data, n, fit_records,
                      method, omap, fit_linear, tail, coast, zero)


def load_models(path: str | Path) -> ModelFile:
    """Read a model file written by ``ehb identify --out FILE.toml``.

    Raises
    ------
    ModelFileError
        For a missing file, bad TOML, another format or version, a missing or
        ill-typed field, or values that contradict each other; the message names
        the file and the field.
    """
    path = Path(path)
    return parse_models(read_file_text(path, "model file", ModelFileError, WRITER), path)


def parse_models(text: str, path: str | Path = "<model file>") -> ModelFile:
    """A model file's text (``models_toml``) read back; ``path`` names it in errors."""
    path = Path(path)
    data = loads_toml(text, path, ModelFileError, WRITER)
    top = Reader(path, data, "", ModelFileError, WRITER)
    fmt = data.get("format")
    if fmt != FORMAT:
        hint = ("that is a controller file of ehb design: it goes to --design (ehb simulate) "
                "or --controller-file (ehb sweep)" if fmt == "ehb-controller"
                else "a plant parameter file goes to --params")
        raise top.fail("format", f"is {fmt!r}, not {FORMAT!r}: not an ehb model file ({hint})")
    if top.integer("format_version") != FORMAT_VERSION:
        raise top.fail("format_version", f"= {data['format_version']} is not {FORMAT_VERSION}, "
                                         "the version this ehb reads")
    top.unknown({"format", "format_version", "stages", "provenance", *STAGES})
    listed = top.get("stages")
    if (not isinstance(listed, list) or not listed or any(s not in STAGES for s in listed)
            or len(set(listed)) != len(listed)):
        raise top.fail("stages", f"must list one or both of {', '.join(STAGES)}, got {listed!r}")
    for s in STAGES:
        if s in listed and s not in data:
            raise top.fail(s, "is listed in stages but the table is missing (a truncated "
                              f"file? write it again with {WRITER})")
        if s in data and s not in listed:
            raise top.fail("stages", f"does not list the [{s}] table the file holds")
    pr = top.sub("provenance")
    pr.unknown({"source", "source_sha256", "sample_rate_hz", "date", "ehb_version"})
    sha = pr.string("source_sha256")
    if len(sha) != 64 or any(c not in "0123456789abcdef" for c in sha):
        raise pr.fail("source_sha256", f"must be 64 lower-case hex digits, got {sha!r}")
    prov = Provenance(pr.string("source"), sha, pr.number("sample_rate_hz"), pr.string("date"),
                      pr.string("ehb_version"))
    stages = {s: _read_stage(top.sub(s), s) for s in STAGES if s in listed}
    return ModelFile(stages, prov)
