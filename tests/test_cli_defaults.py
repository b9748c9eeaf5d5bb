"""Every number a ``--help`` prints, and the README's GPC defaults, are the code's.

Each help is printed by ``ehb ... --help`` and parsed. Every number in an
option's help (equation, figure and paper citations aside) must be one that
``HELP_NUMBERS`` derives from the code for that option, so a help that states a
number the code does not use, or a new number nobody traced to its source,
fails here. Every ``(default ...)`` must equal the parser's default, or where
the parser has none (the value comes from a settings object), that object's.
"""

from __future__ import annotations

import inspect
import re

import pytest

from ehb.cli import build_parser, main
from ehb.cli_common import RCP_PLANT_RUN_S
from ehb.cli_design import TOP
from ehb.control.gpc import NP_MAX, NP_MIN, NU_MAX, NU_MIN, GPCSettings
from ehb.design.search import MOTOR_GRID
from ehb.design.surrogate import NOISE_MPA
from ehb.ident import PAPER_EQ17
from ehb.ident.bench import BenchSettings
from ehb.ident.identify import (
    DEPRESSURIZE_TS_S,
    PRESSURIZE_TS_S,
    identify_depressurize,
    identify_pressurize,
)
from ehb.params import PlantParams
from ehb.reproduce import ALIASES, EXPERIMENTS
from ehb.sim.controllers import MOTOR_GPC, VALVE_GPC, identified_models
from ehb.sim.loop import simulate
from ehb.sim.maneuvers import make_maneuver
from ehb.sim.stopping import DEFAULT_SPEED_KM_H

COMMANDS = [(), ("simulate",), ("identify",), ("reproduce",), ("params",), ("rcp",),
            ("rcp", "run"), ("rcp", "plant"), ("rcp", "controller"), ("design",)]
PRESSURIZE = inspect.signature(identify_pressurize)
PLANT_KHZ = 1e-3 / PlantParams().solver.plant_dt_s
RCP = ("rcp run", "rcp plant", "rcp controller")

#: (command, option) -> the numbers its help may state, each from the code
HELP_NUMBERS: dict[tuple[str, str], list[float]] = {
    ("simulate", "--target"): [make_maneuver("step").step_target_mpa or 0.0],
    ("simulate", "--seed"): [0],
    ("simulate", "--np"): [NP_MIN, NP_MAX, MOTOR_GPC.Np],
    ("simulate", "--nu"): [NU_MIN, NU_MAX, MOTOR_GPC.Nu],
    ("simulate", "--gamma"): [MOTOR_GPC.gamma],
    ("simulate", "--track"): [GPCSettings().track_ramp_steps, GPCSettings().track_rate_mpa_s],
    ("simulate", "--speed-kmh"): [DEFAULT_SPEED_KM_H],
    ("identify", "--na"): [PRESSURIZE.parameters["na"].default],
    ("identify", "--nb"): [PRESSURIZE.parameters["nb"].default],
    ("identify", "--seed"): [BenchSettings().seed],
    ("rcp", "plant"): [PLANT_KHZ],
    ("design", "--np"): [NP_MIN, NP_MAX],
    ("design", "--nu"): [NU_MIN, NU_MAX, *MOTOR_GRID["Nu"]],
    ("design", "--noise"): [NOISE_MPA],
    ("design", "--seed"): [0],
    ("design", "--top"): [TOP],
    **{(c, "--seed"): [0] for c in RCP},
    **{(c, "--duration"): [RCP_PLANT_RUN_S / 3600.0] for c in RCP},     # "plant: 1 h"
}
#: options whose parser default is None: the value they leave to the code
CODE_DEFAULTS: dict[tuple[str, str], float] = {
    ("simulate", "--target"): make_maneuver("step").step_target_mpa or 0.0,
    ("simulate", "--np"): MOTOR_GPC.Np,
    ("simulate", "--nu"): MOTOR_GPC.Nu,
    ("simulate", "--gamma"): MOTOR_GPC.gamma,
}
#: defaults stated in words: (command, option) -> the words
WORD_DEFAULTS = {("simulate", "--duration"): "the maneuver's",
                 ("simulate", "--preview"): "held constant",
                 **{(c, "--duration"): "the maneuver's" for c in RCP}}

CITATION = re.compile(r"\beqs? ?-?\d+(?:-\d+)?|\bFigures? \d+(?:-\d+)?|et al\. \d{4}")
NUMBER = re.compile(r"(?<!\w)\d+(?:\.\d+)?(?!\w)")
DEFAULT = re.compile(r"\(default:? ([^);]+)[);]")


def help_text(argv: tuple[str, ...], capsys, monkeypatch) -> str:
    monkeypatch.setenv("COLUMNS", "1000")      # one line per option
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--help"])
    assert exc.value.code == 0
    return capsys.readouterr().out


def entries(text: str) -> dict[str, str]:
    """Option (or subcommand) -> its help, from the printed argument lists."""
    out: dict[str, str] = {}
    for block in text.split("\n\n"):
        lines = block.splitlines()
        if not lines or lines[0] not in ("options:", "positional arguments:"):
            continue
        key = None
        for line in lines[1:]:
            indent = len(line) - len(line.lstrip())
            if indent < 24:           # a new entry: invocation, then 2+ spaces, then help
                invocation, _, helptext = line.strip().partition("  ")
                key = invocation.split()[0].rstrip(",")
                out[key] = helptext.strip()
            elif key is not None:     # the help on the next line(s)
                out[key] = f"{out[key]} {line.strip()}".strip()
    return out


def actions(argv: tuple[str, ...]) -> dict[str, object]:
    """Option -> the parser's default, for the subparser named by ``argv``."""
    parser = build_parser()
    for name in argv:
        sub = next(a for a in parser._actions if a.dest in ("command", "role"))
        parser = sub.choices[name]  # type: ignore[index]
    return {a.option_strings[0] if a.option_strings else a.dest: a.default
            for a in parser._actions}


def _same(stated: str, value: object) -> bool:
    try:
        return float(stated) == pytest.approx(float(value))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return stated == str(value)


@pytest.mark.parametrize("argv", COMMANDS, ids=lambda a: " ".join(("ehb", *a)))
def test_every_number_in_the_help_is_the_codes(argv, capsys, monkeypatch) -> None:
    cmd = " ".join(argv)
    found = entries(help_text(argv, capsys, monkeypatch))
    assert found, "no options parsed from the help"
    for key, helptext in found.items():
        if (cmd, key) == ("reproduce", "--figure"):
            continue                  # a list of figures: test_figure_list_is_the_suites
        stated = sorted(float(n) for n in NUMBER.findall(CITATION.sub("", helptext)))
        expected = sorted(float(n) for n in HELP_NUMBERS.get((cmd, key), []))
        assert stated == pytest.approx(expected), (
            f"ehb {cmd} --help, {key}: states {stated}, the code has {expected} "
            f"({helptext!r}); format the help from the code's value")


@pytest.mark.parametrize("argv", COMMANDS, ids=lambda a: " ".join(("ehb", *a)))
def test_every_stated_default_is_the_one_used(argv, capsys, monkeypatch) -> None:
    cmd = " ".join(argv)
    defaults = actions(argv)
    for key, helptext in entries(help_text(argv, capsys, monkeypatch)).items():
        for stated in DEFAULT.findall(helptext):
            if (cmd, key) in WORD_DEFAULTS:
                assert stated == WORD_DEFAULTS[(cmd, key)]
            elif defaults.get(key) is not None:
                assert _same(stated, defaults[key]), f"ehb {cmd} {key}: help {stated!r}, " \
                                                     f"parser {defaults[key]!r}"
            else:
                assert (cmd, key) in CODE_DEFAULTS, f"ehb {cmd} {key}: where is {stated!r}?"
                assert _same(stated, CODE_DEFAULTS[(cmd, key)]), f"ehb {cmd} {key}"


def test_cli_defaults_are_the_librarys() -> None:
    # what the CLI passes when a flag is left out is what the library defaults to
    sim, idf = actions(("simulate",)), actions(("identify",))
    assert sim["--seed"] == inspect.signature(simulate).parameters["seed"].default
    assert idf["--seed"] == BenchSettings().seed
    for name in ("na", "nb", "delay", "method"):
        assert idf[f"--{name}"] == PRESSURIZE.parameters[name].default
    for name in ("delay", "method"):
        assert idf[f"--{name}"] == inspect.signature(identify_depressurize).parameters[name].default
    assert not MOTOR_GPC.preview and not VALVE_GPC.preview       # "held constant"


def test_nu_range_is_the_settings(capsys) -> None:
    # the parser refuses what GPCSettings refuses, with the same limits
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--controller", "gpc", "--nu", str(NU_MAX + 1)])
    assert exc.value.code == 2
    assert f"Nu must lie in [{NU_MIN}, {NU_MAX}]" in capsys.readouterr().err
    with pytest.raises(ValueError, match=f"{NU_MIN}..{NU_MAX}"):
        GPCSettings(Np=NP_MAX, Nu=NU_MAX + 1)
    with pytest.raises(ValueError, match=f"{NP_MIN}..{NP_MAX}"):
        GPCSettings(Np=NP_MAX + 1, Nu=1)
    with pytest.raises(SystemExit):
        main(["simulate", "--np", str(NP_MAX + 1)])


def test_figure_list_is_the_suites(capsys, monkeypatch) -> None:
    helptext = entries(help_text(("reproduce",), capsys, monkeypatch))["--figure"]
    listed = re.search(r"\(([\d, -]+)\)", helptext)
    assert listed is not None, helptext
    numbers: set[int] = set()
    for part in listed.group(1).split(","):
        lo, _, hi = part.strip().partition("-")
        numbers |= set(range(int(lo), int(hi or lo) + 1))
    assert numbers == {int(k) for k in (*EXPERIMENTS, *ALIASES) if k.isdigit()}
    assert "suite" in EXPERIMENTS and "'suite'" in helptext


def test_identify_conventions_are_the_codes(capsys, monkeypatch) -> None:
    text = " ".join(help_text(("identify",), capsys, monkeypatch).split())
    rates = [float(ms) for ms in re.findall(r"\) at (\d+) ms, u", text)]
    assert rates == [PRESSURIZE_TS_S * 1e3, DEPRESSURIZE_TS_S * 1e3]
    paper_nb = re.search(r"the paper's nb = d \+ (\d+) .* the paper's model is --nb (\d+)", text)
    assert paper_nb is not None and paper_nb.groups() == (str(PAPER_EQ17.nb),) * 2
    sampling = re.search(r"Uniform sampling at (\d+) ms or a divisor of it \((\d+) ms", text)
    assert sampling is not None
    assert float(sampling.group(1)) == pytest.approx(PRESSURIZE_TS_S * 1e3)
    assert float(sampling.group(2)) == pytest.approx(PlantParams().solver.plant_dt_s * 1e3)


# -- the README --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def readme(pytestconfig) -> str:
    text = (pytestconfig.rootpath / "README.md").read_text(encoding="utf-8")
    return " ".join(text.split())


def test_readme_motor_gpc_is_the_codes(readme: str) -> None:
    m = re.search(r"The default motor GPC is Np = (\d+) \(predictions (\d+)-(\d+) ms ahead\), "
                  r"Nu = (\d+), gamma = ([\d.]+)", readme)
    assert m is not None, "README: the sentence on the default motor GPC is gone"
    Np, first_ms, last_ms, Nu, gamma = m.groups()
    assert (int(Np), int(Nu), float(gamma)) == (MOTOR_GPC.Np, MOTOR_GPC.Nu, MOTOR_GPC.gamma)
    # predictions from d + 1 to d + Np samples ahead, d the identified delay
    model = identified_models(PlantParams()).motor_model
    d, ts_ms = model.delay_samples, model.ts_s * 1e3
    assert (float(first_ms), float(last_ms)) == pytest.approx(
        ((d + 1) * ts_ms, (d + MOTOR_GPC.Np) * ts_ms))


def test_readme_observer_is_the_codes(readme: str) -> None:
    m = re.search(r"observer polynomial `T = \(1 - ([\d.]+) z\^-1\)\^(\d+)`", readme)
    assert m is not None, "README: the observer polynomial is gone"
    assert (float(m.group(1)), int(m.group(2))) == (MOTOR_GPC.observer_pole,
                                                    MOTOR_GPC.observer_order)


def test_readme_paper_choice_is_the_settings_default(readme: str) -> None:
    # GPCSettings' own defaults are the paper's horizons (its docstring says so)
    m = re.search(r"The paper chose Np = (\d+), Nu = (\d+)\.", readme)
    assert m is not None
    assert (int(m.group(1)), int(m.group(2))) == (GPCSettings().Np, GPCSettings().Nu)
    cli = re.search(r"--np (\d+) --nu (\d+) # the paper's choice", readme)
    assert cli is not None and cli.groups() == m.groups()


def test_readme_step_target_is_the_codes(readme: str) -> None:
    m = re.search(r"`step` \(([\d.]+) MPa, `--target MPA`\)", readme)
    assert m is not None
    assert float(m.group(1)) == make_maneuver("step").step_target_mpa
