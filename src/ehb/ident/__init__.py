"""System identification: Hammerstein-ARX by LS/RLS/FFRLS, delays, maps, the bench."""

import numpy as np

from ehb.ident.arx import ARXModel, fit_percent
from ehb.ident.data import DataError, Dataset, read_dataset
from ehb.ident.estimators import FFRLS, RLS, arx_regressors, batch_ls
from ehb.ident.identify import StageResult, identify_depressurize, identify_pressurize
from ehb.ident.modelfile import ModelFile, ModelFileError, load_models, write_models

#: eq 17 and eq 18 of the paper, in this package's conventions (docs/model.md §11)
PAPER_EQ17 = ARXModel(a=np.array([-1.842, 0.8452]), b=np.array([0.0466, 0.0441]),
                      delay_samples=5, ts_s=0.01)
PAPER_EQ18_B = -0.11014
PAPER_EQ18_DELAY_S = 0.03
PAPER_FIT_PERCENT = 94.8

__all__ = ["FFRLS", "PAPER_EQ17", "PAPER_EQ18_B", "PAPER_EQ18_DELAY_S", "PAPER_FIT_PERCENT",
           "RLS", "ARXModel", "DataError", "Dataset", "ModelFile", "ModelFileError",
           "StageResult", "arx_regressors", "load_models", "write_models",
           "batch_ls", "fit_percent", "identify_depressurize", "identify_pressurize",
           "read_dataset"]
