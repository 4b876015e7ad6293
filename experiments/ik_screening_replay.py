"""The batched IK's screening (IKOptions.screen_iterations / screen_keep) on recorded planner candidates
(ik_screening_collect.py): for each setting SCREEN:KEEP (SCREEN 0: every problem runs all 60 steps),
check_grasps four candidates at a time, as the planner calls it; its time, and its feasibility verdicts
against the first setting's.

    python experiments/ik_screening_replay.py 0:16,20:16 OUT1.pkl [OUT2.pkl ...]
"""

import pickle
import sys
import time

import numpy as np

from patchtree_jax import _jax_config
from patchtree_jax.hand.check import check_grasps
from patchtree_jax.hand.ik_jax import IKOptions

_jax_config.enable_cache()
settings = [tuple(map(int, v.split(":"))) for v in sys.argv[1].split(",")]
for path in sys.argv[2:]:
    with open(path, "rb") as fh:
        d = pickle.load(fh)
    pts, nrm = d["points"], d["normals"]
    base = base_angle = None
    for screen, keep in settings:
        opts = IKOptions(screen_iterations=screen, screen_keep=keep)
        check_grasps(d["mesh"], pts[:4], nrm[:4], options=opts, chunk=4)  # compiled before the clock
        t0 = time.perf_counter()
        sols = []
        for s in range(0, len(pts), 4):
            sols += check_grasps(d["mesh"], pts[s : s + 4], nrm[s : s + 4], options=opts, chunk=4)
        seconds = time.perf_counter() - t0
        f = np.array([s.feasible for s in sols])
        angle = np.array([s.normal_error_deg.max() for s in sols])
        if base is None:
            base, base_angle = f, angle
        print(
            f"{path.split('/')[-1]:14s} screen {screen:2d} keep {keep:2d}: {seconds:6.1f} s for {len(pts)} "
            f"feasible {f.sum():3d} (first {np.flatnonzero(f)[:1]}), recorded {d['feasible'].sum()}, "
            f"agree {np.mean(f == base):.3f}, lost {np.sum(base & ~f)}, gained {np.sum(~base & f)}, "
            f"median max-angle {np.median(angle):.1f} vs {np.median(base_angle):.1f}",
            flush=True,
        )
