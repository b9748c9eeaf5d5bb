"""ARX models (eqs 13-14, 17) and the fit measure of identification.

:class:`ARXModel` itself lives in :mod:`ehb.lti`, below both identification and
control; it is re-exported here so that ``from ehb.ident.arx import ARXModel``
keeps working.
"""

from __future__ import annotations

import numpy as np

from ehb.lti import ARXModel

__all__ = ["ARXModel", "fit_percent"]


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    """``100 (1 - ||y - yhat|| / ||y - mean(y)||)``, as MATLAB's ``compare``."""
    y = np.asarray(y, dtype=float)
    den = np.linalg.norm(y - np.mean(y))
    if den == 0.0:
        raise ValueError("fit is undefined for a constant output")
    return float(100.0 * (1.0 - np.linalg.norm(y - np.asarray(yhat)) / den))
