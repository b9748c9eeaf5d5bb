"""Shared fixtures."""

from __future__ import annotations

import pytest

from ehb.params import PlantParams


@pytest.fixture(scope="session")
def params() -> PlantParams:
    return PlantParams()


@pytest.fixture(scope="session")
def stages():
    """Both stages identified on the default plant's virtual bench record (seed 0)."""
    from ehb.ident.bench import BenchSettings, run_bench
    from ehb.ident.identify import identify_depressurize, identify_pressurize

    ds = run_bench(PlantParams(), BenchSettings(seed=0))
    return identify_pressurize(ds), identify_depressurize(ds)


@pytest.fixture(scope="session")
def model_file(stages):
    """Those stages as a model file (in memory), provenance of the virtual bench."""
    from ehb.ident.modelfile import model_file_from_results, provenance_of

    prov = provenance_of(None, 1000.0, source="virtual bench (seed 0)", sha256="0" * 64)
    return model_file_from_results(list(stages), prov)
