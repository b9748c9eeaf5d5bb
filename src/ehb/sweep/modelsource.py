"""``ehb sweep --models FILE [--controller-file FILE]``: one calibration on every set.

Without it, a sweep's GPC runs on the models identified on each parameter set
(each unit calibrated on its own virtual bench). With it, the GPC of every set
runs on one model file's models (``ehb identify --out``) and, with a
controller file (``ehb design``), on its settings: one unit's calibration
judged across the spread of units, as a production controller is.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ehb.sim.batch import Calibration
from ehb.tomlfile import FileFormatError, read_file_bytes


@dataclass(frozen=True)
class ModelSource:
    """The files a sweep's GPC calibration came from, and the calibration.

    ``models_sha256`` and ``design_sha256`` (the files' bytes) go into the
    sweep's fingerprint, so a sweep is resumed only with the same files.
    """

    models_path: str
    models_sha256: str
    calibration: Calibration = field(compare=False, repr=False)
    design_path: str | None = None
    design_sha256: str | None = None

    @classmethod
    def load(cls, models: str | Path, design: str | Path | None = None) -> ModelSource:
        """Read the model file and the controller file designed on it (each file read
        once: the sha256 and the models come from the same bytes).

        Raises
        ------
        ValueError
            A file that is missing or unreadable, a model file without both
            stages and their input maps, a controller file designed on
            another model file; the message names the file and the fix.
        """
        from ehb.design.file import WRITER as DESIGN_WRITER
        from ehb.design.file import DesignFileError, check_pair, parse_design
        from ehb.ident.modelfile import WRITER, ModelFileError, parse_models
        from ehb.sim.model_file import plant_models

        models_sha, text = _read(models, "model file", ModelFileError, WRITER)
        pm = plant_models(parse_models(text, models), models)
        if design is None:
            return cls(str(models), models_sha, Calibration(pm))
        design_sha, dtext = _read(design, "controller file", DesignFileError, DESIGN_WRITER)
        d = parse_design(dtext, design)
        check_pair(d, design, models_sha, models)
        return cls(str(models), models_sha, Calibration(pm, d.motor, d.valve, d.prediction),
                   str(design), design_sha)

    def to_dict(self) -> dict[str, Any]:
        """What decides the runs: the files' sha256 (the paths may move)."""
        out: dict[str, Any] = {"models_sha256": self.models_sha256}
        if self.design_sha256 is not None:
            out["controller_file_sha256"] = self.design_sha256
        return out

    def describe(self) -> dict[str, Any]:
        """For the summary: the files and their sha256."""
        return {"models": self.models_path, "models_sha256": self.models_sha256,
                "controller_file": self.design_path,
                "controller_file_sha256": self.design_sha256}


def _read(path: str | Path, what: str, error: type[FileFormatError], writer: str
          ) -> tuple[str, str]:
    """The file's sha256 (of its bytes, as ``sha256_of``) and its text, from one read."""
    raw, text = read_file_bytes(Path(path), what, error, writer)
    return hashlib.sha256(raw).hexdigest(), text
