"""FMI 2.0 co-simulation: ehb's plant and controllers as FMUs, and plant FMUs in ehb.

* ``export``: ``export_plant``, ``export_controller`` (pythonfmu), ``ehb fmu export``;
* ``plant_fmu``: ``FmuPlant``, a plant FMU behind the plant contract (fmpy),
  ``ehb simulate --plant-fmu``;
* ``cosim``: a small master that runs a controller FMU around a plant FMU;
* ``plant_slave``, ``controller_slave``: the code that runs inside the FMUs;
* ``description``: units and initial unknowns pythonfmu leaves out.

Needs the ``fmi`` extra (``pip install 'ehb[fmi]'``: fmpy and pythonfmu).
"""

from __future__ import annotations

import importlib.util


def require_fmi() -> None:
    """Raise a ValueError that says how to install fmpy and pythonfmu when one is missing."""
    missing = [m for m in ("fmpy", "pythonfmu") if importlib.util.find_spec(m) is None]
    if missing:
        raise ValueError(f"FMI support needs {' and '.join(missing)}: "
                         "pip install 'ehb[fmi]' (or the pinned versions in pyproject.toml)")
