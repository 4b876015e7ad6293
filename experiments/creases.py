"""Contacts on sharp edges and corners: the planner with crease vertices excluded (default) and kept.

For objects with sharp edges, prints per setting: leaves, G0 and G*, the quick test used, the largest
angle between a contact's normal and the normals of the faces at its vertex (0 on a face interior, 45°
on a 90° edge, 54.7° on a cube's corner), and the planning time. With ``--shake``, also plans with the
Shadow Hand and runs the quick shake protocol on each optimal grasp (MuJoCo C): the mean and least
resisted force over the 26 directions, the six-direction verdict, and which shaking axes dropped it.

    python experiments/creases.py [--objects cube cylinder ...] [--shake]

Objects are bundled names, paths (``PATH@SCALE`` to scale a file), or generated: "box" (a 6 x 10 x 15 cm
box), "plate" (10 x 10 cm, 1 mm thick), "finebox" (a 6 x 4 x 3 cm box remeshed to 0.5 mm edges, finer
than the feature scale), "finebox-noisy" (the same with 0.05 mm of vertex noise), "noisy-sphere"
(r = 35 mm, 10,242 vertices, 0.3 mm of radial noise).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

from patchtree_jax import load_mesh
from patchtree_jax.commands.inspect import resolve_mesh_argument
from patchtree_jax.mesh.creases import face_normal_deviation_cos
from patchtree_jax.search import plan

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "meshes"
DEFAULT_OBJECTS = ["box", "cube", "cylinder", "mug", str(SHARED / "milk.stl"), str(SHARED / "can.stl")]


def _resolve(name: str, folder: Path) -> tuple[str, float | None]:
    """``(path, scale)`` of an object argument, writing the generated ones into ``folder``."""
    rng = np.random.default_rng(0)
    if name == "box":
        mesh = trimesh.creation.box(extents=[0.06, 0.10, 0.15])
    elif name == "plate":
        mesh = trimesh.creation.box(extents=[0.10, 0.10, 0.001])
    elif name in ("finebox", "finebox-noisy"):
        box = trimesh.creation.box(extents=[0.06, 0.04, 0.03])
        v, f = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=5e-4)
        if name == "finebox-noisy":
            v = v + rng.normal(0.0, 5e-5, v.shape)
        mesh = trimesh.Trimesh(v, f)
    elif name == "noisy-sphere":
        mesh = trimesh.creation.icosphere(subdivisions=5, radius=0.035)
        mesh.vertices *= 1.0 + rng.normal(0.0, 3e-4 / 0.035, (len(mesh.vertices), 1))
    else:
        path, _, scale = name.partition("@")
        return resolve_mesh_argument(path), (float(scale) if scale else None)
    path = folder / f"{name}.ply"
    mesh.export(path)
    return str(path), None


def _shake(mesh, result) -> dict:
    from patchtree_jax.sim import GraspToTest, ProtocolConfig, plan_and_simulate

    optimal = GraspToTest(
        "optimal", float(result.quality_gstar), result.contact_point, result.contact_normal, result.hand
    )
    run, _ = plan_and_simulate(
        mesh.source, config=ProtocolConfig.quick(), optimal=optimal, mesh=mesh, ordinary=False
    )
    grasp = run.result["grasps"][0]
    forces = np.array([f["force"] for f in grasp["max_resisted_force"]])
    dropped = [a["axis"] for a in grasp["axes"] if a["dropped"]]
    return {
        "mean_force": float(forces.mean()),
        "least_force": float(forces.min()),
        "six": bool(grasp["six_direction_success"]),
        "dropped": ",".join(dropped) or "none",
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=DEFAULT_OBJECTS)
    parser.add_argument("--shake", action="store_true", help="also plan with the Shadow Hand and shake")
    parser.add_argument("--kernel", default="jax", help="quality kernel of the planner (jax, c, cuda)")
    parser.add_argument(
        "--crease-margin", type=float, default=0.002, help="m kept free around creases (0: the creases only)"
    )
    parser.add_argument(
        "--settings", default="excluded,kept", help="which of 'excluded' and 'kept' (creases) to plan with"
    )
    args = parser.parse_args()
    columns = ["object", "crease vertices", "contacts", "leaves", "G0", "G*", "quick test"]
    columns += ["largest normal spread at a contact", "plan s"]
    if args.shake:
        columns += ["hand G*", "mean / least resisted force N", "six directions", "dropped on"]
    print("| " + " | ".join(columns) + " |")
    print("|" + "---|" * len(columns))
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.objects:
            path, scale = _resolve(name, Path(tmp))
            mesh = load_mesh(path, scale=scale)
            cos = face_normal_deviation_cos(mesh.vertices, mesh.faces, mesh.vertex_normals)
            spread = np.degrees(np.arccos(cos))
            for exclude in [name == "excluded" for name in args.settings.split(",")]:
                t0 = time.perf_counter()
                res = plan(mesh, fingers=3, hand="none", exclude_creases=exclude, seed=0, kernel=args.kernel,
                           crease_margin=args.crease_margin)  # fmt: skip
                seconds = time.perf_counter() - t0
                out = res.to_json()
                row = (
                    f"| {Path(path).name} | {int(mesh.crease_vertex.sum()):,} | "
                    f"{'off creases' if exclude else 'creases allowed'} | {out['n_leaves']} | "
                    f"{out['quality_g0']:.4f} | {out['quality_gstar']:.4f} | {out['params']['rejection']} | "
                    f"{spread[res.contact_vertex].max():.1f}° | {seconds:.1f} |"
                )
                if args.shake:
                    hand = plan(mesh, fingers=3, hand="shadow", exclude_creases=exclude, seed=0)
                    if hand.hand is not None and hand.hand.feasible:
                        s = _shake(mesh, hand)
                        row += (
                            f" {hand.quality_gstar:.4f} | {s['mean_force']:.2f} / {s['least_force']:.2f} | "
                            f"{'yes' if s['six'] else 'no'} | {s['dropped']} |"
                        )
                    else:
                        row += " no feasible grasp | | | |"
                print(row, flush=True)


if __name__ == "__main__":
    main()
