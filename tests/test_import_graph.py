"""The package's import graph points one way: each layer imports only layers below it.

Every module under ``src/ehb`` is parsed with ``ast`` (so nothing is imported);
every ``import``/``from ... import`` counts, also inside functions and
``if TYPE_CHECKING:`` blocks. A module may import its own layer and the layers
below, never one above. The layers, bottom first (derived from what each
package needs):

* ``base``: params, ticks, io, maps, jit, tomlfile (ehb's own TOML files), and the
  shared types ``lti`` (ARXModel) and ``rls`` (the least-squares estimators); none of
  them imports anything of ehb but ``jit`` (``maps`` compiles its output map with it);
* ``plant``: the physical plant and its sensors;
* ``control``: the controller contract and the laws (they know no plant, but for
  ``pmpc``, which predicts with a copy of one);
* ``pedal``: the pedal chain and brake assist (a controller wrapper);
* ``results``: ``SimResult``, which holds the pedal chain's signals;
* ``plot``: figures of results;
* ``ident``: identification and its bench (runs the plant, plots its fits);
* ``sim``: the closed loop, maneuvers, metrics, the controller registry;
* ``design``: ``ehb design`` (the identified models as a plant, the search, controller
  files);
* ``rcp``: the two-node bench;
* ``faults``: fault injection, the fault supervisor, the hydraulic fallback, the matrix;
* ``fmi``: FMU export, import and co-simulation (plant, controllers, maneuvers);
* ``experiments``: the paper's figures and their claims;
* ``report``: the HTML report; ``sweep``: sweeps (run the batch engine, plot, write
  HTML in the report's style); ``family bench``: the plant-family benchmark (the
  whole chain, ``ehb design`` included, on plant variants); then ``reproduce``; then
  the CLI helpers; then the CLI.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

#: bottom first; a module belongs to the layer of its longest matching prefix
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("base", ("ehb", "ehb.params", "ehb.ticks", "ehb.io", "ehb.maps", "ehb.lti", "ehb.rls",
              "ehb.jit", "ehb.tomlfile")),
    ("plant", ("ehb.plant",)),
    ("control", ("ehb.control",)),
    ("pedal", ("ehb.pedal",)),
    ("results", ("ehb.results",)),
    ("plot", ("ehb.plot",)),
    ("ident", ("ehb.ident",)),
    ("sim", ("ehb.sim",)),
    ("design", ("ehb.design",)),
    ("rcp", ("ehb.rcp",)),
    ("faults", ("ehb.faults",)),
    ("fmi", ("ehb.fmi",)),
    ("experiments", ("ehb.experiments",)),
    ("report", ("ehb.report_html",)),
    ("sweep", ("ehb.sweep",)),
    ("family bench", ("ehb.experiments.family", "ehb.experiments.family_table",
                      "ehb.experiments.family_figure")),
    ("reproduce", ("ehb.reproduce",)),
    ("cli helpers", ("ehb.cli_common",)),
    ("cli commands", ("ehb.cli_identify", "ehb.cli_rcp", "ehb.cli_faults",
                      "ehb.cli_fmu", "ehb.cli_sweep", "ehb.cli_design", "ehb.cli_simulate")),
    ("cli", ("ehb.cli",)),
]


def module_name(path: Path, src: Path = SRC) -> str:
    """``src/ehb/sim/loop.py`` -> ``ehb.sim.loop``; a package's ``__init__`` -> the package."""
    parts = list(path.relative_to(src).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def all_modules(src: Path = SRC) -> dict[str, Path]:
    return {module_name(p, src): p for p in sorted((src / "ehb").rglob("*.py"))}


def layer_of(module: str) -> int | None:
    """Index into ``LAYERS`` of the longest prefix that matches ``module``."""
    best, best_len = None, -1
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best_len:
                best, best_len = i, len(p)
    return best


def imports_of(module: str, source: str, is_package: bool,
               known: set[str]) -> list[tuple[int, str]]:
    """``(line, imported ehb module)`` for every import in ``source``, nested ones too.

    ``from ehb.x import y`` counts as importing ``ehb.x.y`` when that is a module.
    """
    package = module if is_package else module.rpartition(".")[0]
    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for a in node.names:
                sub = f"{target}.{a.name}"
                found.append((node.lineno, sub if sub in known else target))
    return [(line, t) for line, t in found if t == "ehb" or t.startswith("ehb.")]


def upward_imports(modules: dict[str, Path], src: Path = SRC) -> list[str]:
    """One message per import of a higher layer, naming file, line and both layers."""
    known = set(modules)
    bad = []
    for mod, path in modules.items():
        here = layer_of(mod)
        assert here is not None, mod
        for line, target in imports_of(mod, path.read_text(), path.name == "__init__.py", known):
            there = layer_of(target)
            if there is not None and there > here:
                bad.append(f"{path.relative_to(src)}:{line}: {mod} (layer "
                           f"{LAYERS[here][0]!r}) imports {target} (layer {LAYERS[there][0]!r})")
    return bad


def test_every_module_has_a_layer() -> None:
    missing = [m for m in all_modules() if layer_of(m) is None]
    assert not missing, f"give these modules a layer in LAYERS: {missing}"


def test_no_layer_imports_a_higher_one() -> None:
    bad = upward_imports(all_modules())
    assert not bad, "imports against the layer order:\n" + "\n".join(bad)


def test_the_check_sees_an_upward_import_inside_a_function(tmp_path: Path) -> None:
    # a known-bad tree: the plant reaching into the loop from inside a function,
    # and a relative import of the CLI from the controllers
    for rel, text in {
        "ehb/__init__.py": "",
        "ehb/cli.py": "",
        "ehb/plant/__init__.py": "",
        "ehb/plant/model.py": "import numpy\n\ndef f():\n    from ehb.sim.loop import simulate\n",
        "ehb/control/__init__.py": "from .. import cli\nfrom ehb.params import PlantParams\n",
        "ehb/sim/__init__.py": "",
        "ehb/sim/loop.py": "from ehb.plant.model import f\n",
        "ehb/params.py": "",
    }.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    modules = all_modules(tmp_path)
    known = set(modules)
    found = {m: imports_of(m, p.read_text(), p.name == "__init__.py", known)
             for m, p in modules.items()}
    assert found["ehb.plant.model"] == [(4, "ehb.sim.loop")]
    assert found["ehb.control"] == [(1, "ehb.cli"), (2, "ehb.params")]
    assert sorted(upward_imports(modules, tmp_path)) == [
        "ehb/control/__init__.py:1: ehb.control (layer 'control') imports ehb.cli (layer 'cli')",
        "ehb/plant/model.py:4: ehb.plant.model (layer 'plant') imports ehb.sim.loop (layer 'sim')",
    ]


@pytest.mark.parametrize(("old", "new", "name"), [
    ("ehb.sim.loop", "ehb.results", "SimResult"),
    ("ehb.sim", "ehb.results", "SimResult"),
    ("ehb.ident.arx", "ehb.lti", "ARXModel"),
    ("ehb.ident", "ehb.lti", "ARXModel"),
    ("ehb.ident.estimators", "ehb.rls", "FFRLS"),
    ("ehb.ident", "ehb.rls", "RLS"),
    ("ehb.experiments.gpc_figures", "ehb.experiments.claims", "Claim"),
    ("ehb.experiments.gpc_figures", "ehb.experiments.claims", "Experiment"),
    ("ehb.experiments.gpc_figures", "ehb.sim.limits", "time_optimal_t90"),
    ("ehb.sim", "ehb.sim.limits", "time_optimal_t90"),
])
def test_moved_names_still_import_from_their_old_homes(old: str, new: str, name: str) -> None:
    import importlib

    assert getattr(importlib.import_module(old), name) is getattr(importlib.import_module(new),
                                                                   name)
