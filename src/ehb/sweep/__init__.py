"""``ehb sweep``: many plant variants x maneuvers x controllers, locally or on a dask cluster.

``spec`` draws the runs, ``specfile`` reads a spec from TOML and flags,
``execute`` runs them as dask tasks, ``store`` keeps the rows in Parquet parts,
``summary`` and ``report`` condense them. The defaults below are shared with
the command line (kept here, light to import, so ``ehb --help`` stays quick).
"""

#: the design when none is given: a Latin hypercube
DEFAULT_DESIGN = "lhs"
#: the design's seed when none is given
DEFAULT_SEED = 0
#: a chunk holds about this much simulated time, so that a task's overhead
#: (a few ms to schedule, ship and collect) stays well under 5 % of its run time
CHUNK_PLANT_S = 1000.0
#: rows per Parquet part when none is given
PART_RUNS = 1000
#: a part is written at least this often, so a killed sweep loses little work
PART_MAX_AGE_S = 10.0
