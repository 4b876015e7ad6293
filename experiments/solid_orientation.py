"""Leaf counts of the patch tree with the Platonic solids in their canonical orientation and turned by
one fixed generic rotation (tenth session's finding: axis vectors lie on the canonical icosahedron's
edges, so the Gauss-map split of an axis-aligned face depends on the normals' last bits).

    python experiments/solid_orientation.py [--out experiments/results/s10_solid_orientation.txt]

Objects: a 12 x 8 x 0.4 cm plate and a 60 x 40 x 30 mm box made with trimesh (the plate written as
OBJ and as STL: the same geometry, normals that differ by rounding), and bundled assets. The rotation
is applied to the solid's vertices only (monkeypatched here; the library is unchanged).
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import trimesh
from scipy.spatial.transform import Rotation

import patchtree_jax.sphere.solids as solids
from patchtree_jax.mesh import asset_path, load_mesh
from patchtree_jax.tree import build_tree

ROTATION = Rotation.from_rotvec([0.3141, 0.2718, 0.1618]).as_matrix()  # fixed, generic
SETTINGS = (
    (math.pi / 5, 1.0, "icosahedron"),
    (8 * math.pi / 5, 5.0, "icosahedron"),
    (8 * math.pi / 5, 5.0, "tetrahedron"),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None, help="also write the table to this file")
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp())
    plate = trimesh.creation.box(extents=[0.12, 0.08, 0.004])
    plate.export(folder / "plate.obj")
    plate.export(folder / "plate.stl")
    trimesh.creation.box(extents=[0.06, 0.04, 0.03]).export(folder / "box.stl")
    paths = {
        "plate.obj": folder / "plate.obj",
        "plate.stl": folder / "plate.stl",
        "box.stl": folder / "box.stl",
    }
    paths |= {name: asset_path(name) for name in ("cube", "potato", "mug", "cup", "bottle")}
    meshes = {name: load_mesh(path) for name, path in paths.items()}
    canonical = solids._solid_vertices
    lines = [
        "object      " + "  ".join(f"{s[2][:3]} dg={s[0]:.2f} c={s[1]:g}: canon / rotated" for s in SETTINGS)
    ]
    counts: dict[str, list[tuple[int, int]]] = {name: [] for name in meshes}
    for turned in (False, True):
        solids._solid_vertices = (lambda n: canonical(n) @ ROTATION.T) if turned else canonical
        for name, mesh in meshes.items():
            for dg, c, solid in SETTINGS:
                counts[name].append(
                    build_tree(mesh, delta_g=dg, delta_tau=c * mesh.rho, solid=solid).n_leaves
                )
    solids._solid_vertices = canonical
    k = len(SETTINGS)
    for name, row in counts.items():
        cells = "  ".join(f"{row[i]:>27d} / {row[i + k]:<7d}" for i in range(k))
        lines.append(f"{name:<11} {cells}")
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
