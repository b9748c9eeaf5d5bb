"""Build ehb's FMUs with pythonfmu: the plant and a controller (``ehb fmu export``).

Each FMU carries its slave script (``plant_slave.py``, ``controller_slave.py``),
pythonfmu's own Python files, its binaries (Linux and Windows, 64 bit) and the
settings it was exported with among its resources. It runs ehb inside the
host's Python: the machine that loads it needs Python 3 with ehb installed
(and, on Linux, its ``libpython`` findable; README, "FMI co-simulation").

The FMU is built beside its target under a temporary name and renamed, so the
target appears whole or not at all.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from ehb.fmi import require_fmi
from ehb.params import PlantParams

HERE = Path(__file__).resolve().parent


def _build(script: str, out: Path, resources: dict[str, str]) -> Path:
    require_fmi()
    from pythonfmu import FmuBuilder

    out = Path(out)
    if out.suffix != ".fmu":
        raise ValueError(f"the FMU's name must end in .fmu, got {out.name!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.stem}.", suffix=".fmu")
    os.close(fd)
    try:
        with tempfile.TemporaryDirectory(prefix="ehb_fmu_") as res_dir:
            files = []
            for name, text in resources.items():
                path = Path(res_dir) / name
                path.write_text(text, encoding="utf-8")
                files.append(path)
            FmuBuilder.build_FMU(HERE / script, dest=tmp, project_files=files)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)       # mkstemp makes it private; an FMU is for sharing
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out


def export_plant(out: str | Path, params: PlantParams | None = None) -> Path:
    """Write the plant FMU (``plant_slave.EhbPlant``) with ``params`` as its defaults."""
    p = params if params is not None else PlantParams()
    return _build("plant_slave.py", Path(out), {"ehb_params.toml": p.to_toml()})


#: a controller FMU's model file and controller file among its resources
MODELS_FILE = "ehb_models.toml"
DESIGN_FILE = "ehb_design.toml"


def export_controller(out: str | Path, controller: str = "gpc-dz",
                      params: PlantParams | None = None, brake_assist: bool = False,
                      models: str | Path | None = None,
                      design: str | Path | None = None) -> Path:
    """Write a controller FMU (``controller_slave.EhbController``).

    ``controller`` is a name of ``ehb simulate --list``; GPCs are designed on
    the models identified on ``params``' plant when the FMU initialises, or,
    with ``models`` (a model file, ``ehb identify DATA --out FILE.toml``), on
    that file's models, with ``design`` (a controller file of ``ehb design``
    for that model file) the settings it chose. Both files travel inside the
    FMU as they are.
    """
    from ehb.sim.controllers import CONTROLLERS
    from ehb.sim.model_file import MODEL_CONTROLLERS, load_plant_models

    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; known: {', '.join(CONTROLLERS)}")
    p = params if params is not None else PlantParams()
    files = {"ehb_params.toml": p.to_toml()}
    if design is not None and models is None:
        raise ValueError(f"--design {design} needs --models MODEL.toml: the model file it was "
                         "designed on")
    if models is not None:
        if controller not in MODEL_CONTROLLERS:
            raise ValueError(f"--models builds a GPC controller: {', '.join(MODEL_CONTROLLERS)}; "
                             f"{controller!r} does not use identified models")
        load_plant_models(models)                       # refused here, not in the host
        files[MODELS_FILE] = Path(models).read_text(encoding="utf-8")
    if design is not None and models is not None:
        from ehb.design.file import check_pair, load_design
        from ehb.ident.modelfile import sha256_of

        check_pair(load_design(design), design, sha256_of(models), models)
        files[DESIGN_FILE] = Path(design).read_text(encoding="utf-8")
    files["ehb_controller.json"] = json.dumps({"controller": controller,
                                               "brake_assist": brake_assist})
    return _build("controller_slave.py", Path(out), files)
