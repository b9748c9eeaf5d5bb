"""``ehb.jit.njit_cached``: numba's disk cache dropped when a compiled-in twin changes.

The reference is numba's documented limitation (its cache is keyed on the
cached function's own file, "changes to functions called by the cached
function are not detected"): without the dependency digest the second run
below loads the first run's machine code and prints the old value.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytest.importorskip("numba")

LOOP = """
from ehb.jit import njit_cached
from twin import value

def loop(x):
    return value(x)

loop_fn = njit_cached(loop, depends=("twin",))
print(loop_fn(2.0))
"""


def _run(folder: Path) -> str:
    out = subprocess.run([sys.executable, "-c", f"import sys; sys.path.insert(0, {str(folder)!r}); "
                          "import loopmod"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_a_changed_twin_is_compiled_anew(tmp_path: Path) -> None:
    (tmp_path / "loopmod.py").write_text(textwrap.dedent(LOOP))
    twin = tmp_path / "twin.py"
    twin.write_text("from ehb.jit import jitable\n\n@jitable\ndef value(x):\n"
                    "    return x + 1.0\n")
    assert _run(tmp_path) == "3.0"
    assert list((tmp_path / "__pycache__").glob("loopmod.loop-*.nbi"))   # cached
    twin.write_text("from ehb.jit import jitable\n\n@jitable\ndef value(x):\n"
                    "    return x * 10.0\n")
    assert _run(tmp_path) == "20.0"
    assert _run(tmp_path) == "20.0"                                      # and cached again
