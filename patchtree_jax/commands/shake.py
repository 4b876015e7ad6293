"""``patchtree shake MESH``: simulate the optimal and an ordinary grasp (Section VI tests).

Plans the optimal grasp with the Shadow Hand first unless ``--grasp plan.json`` (the output of
``patchtree plan --hand shadow --json``) is given, picks an ordinary grasp (a random feasible
force-closure grasp, seeded), and runs resisted-force, shake (y and z) and six-direction tests of
both in one batch of rollouts.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from patchtree_jax.commands.plan import add_search_options
from patchtree_jax.errors import ParameterError, SimulationError


def register(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "shake",
        help="simulate the planned and an ordinary grasp: forces and shakes",
        description=(
            "Plan the best grasp with the Shadow Hand (or read it from --grasp plan.json), pick an ordinary "
            "force-closure grasp the hand reaches (seeded), and simulate both in MuJoCo (C or MJX): the "
            "largest force each resists in 26 directions (6 with --quick), shakes along y and z with "
            "growing acceleration, and the six-direction test. Both grasps get the same total normal force "
            "(--grip-force)."
        ),
    )
    parser.add_argument("mesh", help="mesh file or bundled asset name")
    parser.add_argument("--grasp", help="plan JSON (patchtree plan --hand shadow --json); planned if absent")
    parser.add_argument(
        "--fingers",
        type=int,
        choices=(3, 4, 5),
        default=None,
        help="fingers m when planning (default 3; with --grasp: the plan's)",
    )
    parser.add_argument(
        "--mu", type=float, default=None, help="friction coefficient (default 0.5; with --grasp: the plan's)"
    )
    parser.add_argument(
        "--backend", choices=("auto", "mjx", "mujoco"), default="auto", help="rollout backend"
    )
    parser.add_argument("--devices", type=int, default=None, help="MJX: shard the batch over N devices")
    parser.add_argument("--seed", type=int, default=0, help="seed of planning and of the ordinary grasp")
    parser.add_argument("--no-ordinary", action="store_true", help="test the optimal grasp only")
    parser.add_argument("--quick", action="store_true", help="small fast configuration (CI)")
    parser.add_argument("--png", help="save polytopes and acceleration-vs-time traces to this PNG")
    add_sim_options(parser)
    add_search_options(parser)
    return parser


def add_sim_options(parser: argparse.ArgumentParser) -> None:
    """The mesh's ``--scale`` and ``--feature-scale`` and the grip (``--grip-force``, ``--squeeze``) of
    the simulated grasps (shake and report share them)."""
    from patchtree_jax.cli import add_surface_flags

    parser.add_argument("--scale", type=float, default=None, help="factor applied to the file's coordinates")
    add_surface_flags(parser)
    grip = parser.add_mutually_exclusive_group()
    grip.add_argument(
        "--grip-force",
        type=float,
        default=None,
        help="N: every grasp's total normal force, the same for all (default: 2 weight / mu, twice the "
        "least with which friction alone carries the weight; the paper's hardware tests kept it at 3 N); "
        "a grasp that needs more to balance the weight drops",
    )
    grip.add_argument(
        "--squeeze",
        type=float,
        default=None,
        help="instead: each grasp's total normal force as this multiple (>= 1) of the least that balances "
        "the weight (a weak grasp is then squeezed harder than a good one)",
    )


def check_sim_options(args) -> None:
    """ParameterError for a grip or scale out of range (before any work)."""
    if args.squeeze is not None and not (np.isfinite(args.squeeze) and args.squeeze >= 1.0):
        raise ParameterError(f"--squeeze must be >= 1, got {args.squeeze}")
    if args.grip_force is not None and not (np.isfinite(args.grip_force) and args.grip_force > 0):
        raise ParameterError(f"--grip-force must be a positive number of newtons, got {args.grip_force}")
    if args.scale is not None and not (np.isfinite(args.scale) and args.scale > 0):
        raise ParameterError(f"--scale must be a positive number, got {args.scale}")
    if args.mu is not None and not (np.isfinite(args.mu) and args.mu > 0):
        raise ParameterError(f"--mu must be a positive finite friction coefficient, got {args.mu}")


def _hand_from_json(hand: dict) -> SimpleNamespace:
    pose = hand.get("object_pose") or {}
    return SimpleNamespace(
        feasible=bool(hand.get("feasible")),
        fingers=tuple(hand["fingers"]),
        qpos={str(k): float(v) for k, v in hand["qpos"].items()},
        object_pos=np.asarray(pose["pos"], dtype=np.float64),
        object_quat_wxyz=np.asarray(pose["quat"], dtype=np.float64),
    )


#: rad: how far beyond its limit a joint of a ``--grasp`` plan may be (a simulated or rounded posture
#: sits a hair past a limit); a joint farther out is a posture the hand cannot take.
JOINT_RANGE_SLACK_RAD = 0.01


def _check_hand_json(path: str, grasp) -> None:
    """ParameterError naming ``path`` unless the plan's hand solution is one the hand model can take:
    marked feasible, one distinct Shadow Hand distal body per contact, every hinge of the model given
    (no other), each within its range (``JOINT_RANGE_SLACK_RAD``), and non-zero contact normals."""
    from patchtree_jax.hand.model import DISTAL_BODIES, hand_info

    hand = grasp.hand
    if not hand.feasible:
        raise ParameterError(
            f"{path}: the plan's hand solution is not feasible (the Shadow Hand does not reach its "
            "contacts), so there is no grasp to simulate"
        )
    wrong = [f for f in hand.fingers if f not in DISTAL_BODIES]
    if wrong:
        raise ParameterError(f"{path}: unknown fingers {wrong} (the Shadow Hand's are {list(DISTAL_BODIES)})")
    if len(set(hand.fingers)) != len(hand.fingers):
        raise ParameterError(f"{path}: a finger touches more than one contact ({list(hand.fingers)})")
    info = hand_info()
    missing = [n for n in info.joint_names if n not in hand.qpos]
    unknown = [n for n in hand.qpos if n not in info.joint_names]
    if missing or unknown:
        raise ParameterError(
            f"{path}: hand qpos does not match the Shadow Hand's joints"
            + (f" (missing {missing})" if missing else "")
            + (f" (unknown {unknown})" if unknown else "")
        )
    for name, (lo, hi) in zip(info.joint_names, info.joint_range, strict=True):
        value = hand.qpos[name]
        if not lo - JOINT_RANGE_SLACK_RAD <= value <= hi + JOINT_RANGE_SLACK_RAD:
            raise ParameterError(
                f"{path}: joint {name} = {value:.4g} rad is outside its range [{lo:.4g}, {hi:.4g}] rad"
            )
    if np.any(np.linalg.norm(grasp.normals, axis=1) < 1e-9):
        raise ParameterError(f"{path}: a contact normal is zero")


def _optimal_from_json(path: str):
    from patchtree_jax.sim.simulate import GraspToTest

    try:
        data = json.loads(Path(path).read_text())
        if not isinstance(data, dict):
            raise TypeError(f"a {type(data).__name__}, not an object")
        contacts = data["contacts"]
        hand = data.get("hand")
        if not hand:
            planned_with = (data.get("params") or {}).get("hand")
            if data.get("grasp_found") is False:
                reason = "(the planner found no force-closure grasp)"
            elif planned_with == "shadow":
                reason = "(no candidate is reachable by the Shadow Hand: plan with more --hand-candidates)"
            else:
                reason = "(plan with --hand shadow)"
            raise SimulationError(f"{path}: the plan has no hand solution {reason}")
        if not isinstance(hand.get("qpos"), dict):
            raise TypeError("hand.qpos is not an object of joint angles by name")
        grasp = GraspToTest(
            label="optimal",
            quality=float(data["quality_gstar"]),
            points=np.array([c["point"] for c in contacts], dtype=np.float64),
            normals=np.array([c["normal"] for c in contacts], dtype=np.float64),
            hand=_hand_from_json(hand),
        )
        mu = float(data.get("mu", 0.5))
    except KeyError as exc:
        raise ParameterError(f"{path}: not a readable plan JSON (no field {exc})") from exc
    except (OSError, ValueError, TypeError, AttributeError) as exc:
        raise ParameterError(f"{path}: not a readable plan JSON ({exc})") from exc
    pose = grasp.hand
    numbers = [grasp.points, grasp.normals, pose.object_pos, pose.object_quat_wxyz, [*pose.qpos.values(), mu]]
    if not all(np.all(np.isfinite(np.asarray(a, dtype=np.float64))) for a in numbers):
        raise ParameterError(f"{path}: the plan holds NaN or infinite numbers")
    if grasp.points.ndim != 2 or grasp.points.shape[1:] != (3,) or grasp.normals.shape != grasp.points.shape:
        raise ParameterError(f"{path}: contacts need a 3-vector point and normal each")
    if len(pose.fingers) != len(grasp.points):
        n_fingers = len(pose.fingers)
        raise ParameterError(f"{path}: {len(grasp.points)} contacts but {n_fingers} fingers in the hand")
    if pose.object_pos.shape != (3,) or pose.object_quat_wxyz.shape != (4,):
        raise ParameterError(f"{path}: object_pose needs pos [3] and quat [4] (w, x, y, z)")
    if not 0.5 < np.linalg.norm(pose.object_quat_wxyz) < 2.0:
        raise ParameterError(
            f"{path}: object_pose quat is not a rotation (norm {np.linalg.norm(pose.object_quat_wxyz):g})"
        )
    _check_hand_json(path, grasp)
    return grasp, mu


def _check_contacts_on_mesh(grasp_path: str, mesh_name: str, points: np.ndarray, mesh) -> None:
    """Refuse a plan whose contacts lie off this mesh's surface by more than 2 mm (a plan of another mesh).

    The distance to the nearest vertex, less the farthest any surface point lies from its triangle's
    nearest vertex (the longest edge over sqrt(3)), is a lower bound on the distance to the surface: a
    contact on the surface is never refused."""
    from scipy.spatial import cKDTree

    from patchtree_jax.hand.penetration import vertex_gap_m

    distance, _ = cKDTree(mesh.vertices).query(points)
    off = distance - vertex_gap_m(mesh.vertices, mesh.faces)
    worst = int(np.argmax(off)) if len(off) else 0
    if len(off) and off[worst] > 2e-3:
        raise ParameterError(
            f"{grasp_path}: contact {worst} lies at least {off[worst] * 1e3:.3g} mm off the surface of "
            f"{mesh_name}: the plan was made for another mesh (or another --scale or --no-refine)"
        )


def run(args) -> dict:
    from patchtree_jax._io import check_output_path
    from patchtree_jax.cli import refine_option
    from patchtree_jax.sim.rollout import import_mjx

    check_output_path(args.png, ".png")  # its folder must exist and be writable

    import_mjx()  # mujoco.mjx prints optional-backend notices on stdout at import: send them to stderr
    from patchtree_jax.sim.protocols import ProtocolConfig
    from patchtree_jax.sim.simulate import picture_data, plan_and_simulate

    check_sim_options(args)
    from patchtree_jax.sim.rollout import resolve_backend

    if args.devices is not None and args.devices < 1:
        raise ParameterError(f"--devices must be a positive number of devices (got {args.devices})")
    if args.devices not in (None, 1) and resolve_backend(args.backend) != "mjx":  # "auto" is MJX on a GPU
        raise ParameterError(
            f"--devices shards MJX rollouts: it needs --backend mjx (--backend {args.backend} runs MuJoCo C "
            "here, on threads)"
        )
    progress = not getattr(args, "quiet", False)
    mu, optimal, mesh = 0.5 if args.mu is None else args.mu, None, None
    if args.grasp:
        from patchtree_jax.mesh import load_mesh
        from patchtree_jax.search.planner import resolve_mesh_path

        mesh = load_mesh(
            resolve_mesh_path(args.mesh),
            scale=args.scale,
            feature_scale=args.feature_scale,
            refine=refine_option(args),
        )
        optimal, mu = _optimal_from_json(args.grasp)
        _check_contacts_on_mesh(args.grasp, args.mesh, optimal.points, mesh)
        if args.fingers is not None and args.fingers != len(optimal.points):
            raise ParameterError(
                f"{args.grasp}: the plan has {len(optimal.points)} fingers, and --fingers asks for "
                f"{args.fingers}"
            )
        if args.mu is not None and not np.isclose(args.mu, mu, rtol=1e-9, atol=0.0):
            raise ParameterError(
                f"{args.grasp}: the plan was made with mu = {mu:g}, and --mu asks for {args.mu:g} "
                "(plan again with that mu, or leave --mu out)"
            )
    config = ProtocolConfig.quick() if args.quick else ProtocolConfig()
    sim, _ = plan_and_simulate(
        args.mesh,
        fingers=args.fingers or 3,  # used only when planning; with --grasp the plan's contacts decide
        mu=mu,
        seed=args.seed,
        ordinary=not args.no_ordinary,
        config=config,
        squeeze=args.squeeze,
        grip_force=args.grip_force,
        backend=args.backend,
        devices=args.devices,
        progress=progress,
        optimal=optimal,
        mesh=mesh,
        hand_candidates=args.hand_candidates,
        kernel=args.kernel,
        exclude_creases=args.exclude_creases,
        scale=args.scale,
        feature_scale=args.feature_scale,
        refine=refine_option(args),
    )
    out = dict(sim.result)
    out["mesh"] = str(args.mesh)
    out["quick"] = bool(args.quick)
    if args.png:
        from patchtree_jax.viz.sim_plots import plot_shake_report

        polytopes, traces = picture_data(sim)
        plot_shake_report(polytopes, traces, args.png)
        out["png"] = str(args.png)
    return out
