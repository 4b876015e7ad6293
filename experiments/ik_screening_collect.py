"""The planner's hand candidates of one object, for ik_screening_replay.py: runs plan(MESH, hand="shadow")
with check_grasps wrapped so that it records every candidate it is given (points, normals, verdict).

    python experiments/ik_screening_collect.py MESH OUT.pkl [SCALE]

SCALE: the factor applied to the file's coordinates (plan's ``scale``; bunny.obj and duck.obj of
../shared/meshes are stored in the wrong units).
"""

import pickle
import sys

import numpy as np

import patchtree_jax as pt
import patchtree_jax.hand as hand
from patchtree_jax import _jax_config
from patchtree_jax.hand import check

_jax_config.enable_cache()
points_seen, normals_seen, verdicts, meshes = [], [], [], []
original = check.check_grasps


def recording(mesh, points, normals, **kw):
    out = original(mesh, points, normals, **kw)
    meshes.append(mesh)
    points_seen.append(np.asarray(points))
    normals_seen.append(np.asarray(normals))
    verdicts.append([s.feasible for s in out])
    return out


hand.check_grasps = recording  # the planner imports it from patchtree_jax.hand when it runs
pt.plan(sys.argv[1], hand="shadow", scale=float(sys.argv[3]) if len(sys.argv) > 3 else None)
feasible = np.concatenate(verdicts)
record = dict(mesh=meshes[0], points=np.concatenate(points_seen), normals=np.concatenate(normals_seen))
with open(sys.argv[2], "wb") as fh:
    pickle.dump({**record, "feasible": feasible}, fh)
print(len(feasible), "candidates; the first feasible:", np.flatnonzero(feasible)[:5])
