"""How close can any pedal bring Figure 16's brake-assist timing? A search over profiles.

The paper (Figures 15-16): the pedal starts at 0.7 s, brake assist (eq 24) fires at
0.8 s, and the wheel pressure with BA passes the no-BA EHB at 0.84 s and the vacuum
booster at 0.88 s. This script runs ``ehb.experiments.pedal_figures.ba_runs`` (gpc-dz
on the built-in plant, without and with BA, the VBB on the same pedal through eq 22's
P-D curve) over a grid of pedal profiles that start at 0.7 s: a stab to ``d1`` mm by
``t1``, a slow part of ``dm`` mm to ``tm``, then a push to 18 mm by ``t2``. It prints
the profiles whose three times come closest to the paper's (the largest of the three
errors), and what eq 17 alone gives: the paper's identified pressurising model at
full input from rest from the moment BA fires, against eq 22's pressure at the 8 mm
that eq 24 needs at that moment.

Usage: ``python bench/fig16_profiles.py [--coarse]`` (1440 profiles, about 20 s;
``--coarse``: 36).
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from ehb.experiments.pedal_figures import PAPER_FIG16_S, ba_runs
from ehb.ident import PAPER_EQ17
from ehb.params import PlantParams
from ehb.pedal.profiles import PedalProfile
from ehb.pedal.reference import GaussianMap
from ehb.sim.maneuvers import profile_maneuver


def eq17_time(t_fire_s: float) -> float:
    """When the paper's eq 17 (``ehb.ident.PAPER_EQ17``: ``u(k-1-d)``, d = 5), at full
    input from ``t_fire_s`` and from rest, first reaches eq 22's pressure at 8 mm (the
    travel eq 24 needs when BA fires): the crossing a pedal held at 8 mm would give,
    were the pump idle before BA."""
    p8 = float(GaussianMap()(np.array([8.0]))[0])
    y = PAPER_EQ17.simulate(np.ones(60))
    k = int(np.flatnonzero(y >= p8)[0])
    return t_fire_s + PAPER_EQ17.ts_s * k


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--coarse", action="store_true", help="a 36-profile grid")
    args = ap.parse_args()
    params = PlantParams()
    if args.coarse:
        grid = itertools.product((0.74, 0.76, 0.78), (8.2, 8.5, 9.0), (0.9,), (0.3, 1.5),
                                 (1.6, 2.2))
    else:
        grid = itertools.product((0.73, 0.74, 0.75, 0.76, 0.77, 0.78), (8.0, 8.2, 8.5, 8.8, 9.2),
                                 (0.85, 0.9, 0.95, 1.0), (0.3, 0.8, 1.5, 2.5), (1.3, 1.6, 2.2))
    rows = []
    start = time.perf_counter()
    for t1, d1, tm, dm, t2 in grid:
        prof = PedalProfile(np.array([0.0, 0.7, t1, tm, t2, 3.0]),
                            np.array([0.0, 0.0, d1, d1 + dm, 18.0, 18.0]))
        v = ba_runs(params, profile_maneuver(prof, 1.6))["values"]
        errs = [abs(v[k] - ref) if v[k] is not None else np.inf
                for k, ref in PAPER_FIG16_S.items()]
        rows.append((max(errs), (t1, d1, tm, dm, t2), v))
    rows.sort(key=lambda r: r[0])
    wall = time.perf_counter() - start
    keys = list(PAPER_FIG16_S)
    print(f"{len(rows)} profiles in {wall:.1f} s; paper: "
          + ", ".join(f"{k} {PAPER_FIG16_S[k]:g} s" for k in keys))
    print("worst error  t1    d1    tm    dm    t2   | " + "  ".join(keys))
    for err, (t1, d1, tm, dm, t2), v in rows[:10]:
        times = "  ".join(f"{v[k]:.3f}" if v[k] is not None else "none" for k in keys)
        print(f"   {err:.3f} s   {t1:.2f} {d1:5.1f} {tm:5.2f} {dm:5.1f} {t2:5.2f} | {times}")
    fired = min(v["ba_trigger_s"] for _, _, v in rows if v["ba_trigger_s"] is not None)
    print(f"earliest BA trigger over the grid: {fired:.2f} s")
    print(f"eq 17 from rest: full input from {PAPER_FIG16_S['ba_trigger_s']:g} s reaches "
          f"eq 22's pressure at 8 mm at {eq17_time(PAPER_FIG16_S['ba_trigger_s']):.2f} s")


if __name__ == "__main__":
    main()
