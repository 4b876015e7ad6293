"""The planner on one object posed by random rigid motions: the solid laid along the principal axes
(``gauss_frame="principal"``, the default since the fourteenth session) against the file's axes.

    python experiments/pose_invariance.py [--objects potato,mouse,pebble,mug] [--poses 4]
        [--out experiments/results/s14_pose_invariance.txt]

Pose 0 is the asset as stored; pose k > 0 turns it by ``Rotation.random(random_state=k)`` and moves it
by (0.3, -0.1, 0.05) m. Per object and frame: leaves, G* per pose, its spread (max/min - 1), and
whether every pose chose the same contact vertices (the mesh's vertex order does not change with the
pose). Three fingers, no hand, the default kernel.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from patchtree_jax.mesh import asset_path, load_mesh
from patchtree_jax.search import auto_tree, plan


def posed(folder: Path, name: str, k: int) -> Path:
    mesh = trimesh.load(asset_path(name), force="mesh")
    if k:
        motion = np.eye(4)
        motion[:3, :3] = Rotation.random(random_state=k).as_matrix()
        motion[:3, 3] = [0.3, -0.1, 0.05]
        mesh.apply_transform(motion)
    path = folder / f"{name}_{k}.ply"
    mesh.export(path)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="potato,mouse,pebble,mug")
    parser.add_argument("--poses", type=int, default=4)
    parser.add_argument("--out", default=None, help="also write the table to this file")
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp())
    lines = [
        "| object | frame | leaves per pose | G* per pose | spread | same contacts |",
        "|---|---|---|---|---|---|",
    ]
    for name in args.objects.split(","):
        meshes = [load_mesh(posed(folder, name, k)) for k in range(args.poses)]
        for frame in ("principal", "file"):
            leaves, gstar, contacts = [], [], []
            for mesh in meshes:
                tree, _, _ = auto_tree(mesh, 3, gauss_frame=frame, exclude_creases=True)
                res = plan(mesh, fingers=3, hand="none", tree=tree)
                leaves.append(res.n_leaves)
                gstar.append(res.quality_gstar)
                contacts.append(tuple(sorted(int(v) for v in res.contact_vertex)))
            spread = max(gstar) / min(gstar) - 1.0
            qualities = ", ".join(f"{q:.4f}" for q in gstar)
            same = "yes" if len(set(contacts)) == 1 else "no"
            counts = ", ".join(map(str, leaves))
            lines.append(f"| {name} | {frame} | {counts} | {qualities} | {100 * spread:.2f} % | {same} |")
            print(lines[-1], flush=True)
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
