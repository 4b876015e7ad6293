"""One call from grasps on a mesh to the Section VI test results (the ``patchtree shake`` pipeline)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from patchtree_jax.errors import SimulationError
from patchtree_jax.plan_options import FEATURE_SCALE_M
from patchtree_jax.sim.controller import GraspCommand, grasp_command
from patchtree_jax.sim.disturbance import Disturbance
from patchtree_jax.sim.protocols import BatchLayout, ProtocolConfig, run_protocols
from patchtree_jax.sim.rollout import Trace, resolve_backend
from patchtree_jax.sim.scene import SimScene, build_scene_for_mesh


@dataclass(frozen=True, eq=False)
class SimulationRun:
    """Everything one ``simulate_grasps`` call produced (for pictures and further analysis)."""

    result: dict
    trace: Trace
    layout: BatchLayout
    disturbance: Disturbance
    scene: SimScene
    config: ProtocolConfig


@dataclass(frozen=True, eq=False)
class GraspToTest:
    """A grasp to simulate.

    Attributes:
        label: "optimal" or "ordinary" (free text).
        quality: its Ferrari–Canny quality.
        points, normals: ``[m, 3]`` object-frame contacts (m) and outward unit normals.
        hand: a feasible ``HandSolution`` (qpos by joint name, object pose in the world, fingers).
    """

    label: str
    quality: float
    points: np.ndarray
    normals: np.ndarray
    hand: object


def hand_qpos_vector(scene: SimScene, hand) -> np.ndarray:
    """``[nh]`` hand joint angles in the scene's order from a ``HandSolution.qpos`` dict."""
    qpos = hand.qpos
    missing = [n for n in scene.hand_joint_names if n not in qpos]
    if missing:
        raise SimulationError(f"the hand solution lacks joints {missing}")
    return np.array([float(qpos[n]) for n in scene.hand_joint_names])


#: The default grip: every grasp's total normal force is this many times weight / mu, the least total
#: with which friction alone carries the weight (contacts on the object's sides), the same for every
#: grasp compared, as the paper's hardware tests kept the sums at 3 N for all grasps.
GRIP_FRICTION_MULTIPLE = 2.0


def grip_settings(
    scene: SimScene, squeeze: float | None, grip_force: float | None
) -> tuple[float, float | None]:
    """``(squeeze, grip_force)`` for ``grasp_command``: an explicit ``squeeze`` (each grasp at that
    multiple of its own least balancing force), else ``grip_force`` N, by default
    ``GRIP_FRICTION_MULTIPLE`` times weight / mu (the same total normal force for every grasp)."""
    if squeeze is not None and grip_force is not None:
        raise SimulationError("give a squeeze or a grip force, not both")
    if squeeze is not None:
        return float(squeeze), None
    if grip_force is None:
        weight = scene.object_mass * float(np.linalg.norm(scene.model.opt.gravity))
        grip_force = GRIP_FRICTION_MULTIPLE * weight / scene.mu
    return 2.0, float(grip_force)


def command_for(
    scene: SimScene, grasp: GraspToTest, *, squeeze: float, grip_force: float | None = None
) -> GraspCommand:
    if grasp.hand is None or not grasp.hand.feasible:
        raise SimulationError(f"{grasp.label} grasp has no feasible hand solution to simulate")
    return grasp_command(
        scene,
        hand_qpos_vector(scene, grasp.hand),
        np.asarray(grasp.hand.object_pos, dtype=np.float64),
        np.asarray(grasp.hand.object_quat_wxyz, dtype=np.float64),
        np.asarray(grasp.points, dtype=np.float64),
        np.asarray(grasp.normals, dtype=np.float64),
        list(grasp.hand.fingers),
        squeeze=squeeze,
        grip_force=grip_force,
    )


def simulate_grasps(
    mesh,
    grasps: list[GraspToTest],
    *,
    mu: float = 0.5,
    config: ProtocolConfig | None = None,
    squeeze: float | None = None,
    grip_force: float | None = None,
    backend: str = "auto",
    devices: int | None = None,
    progress: bool = False,
    scene: SimScene | None = None,
) -> SimulationRun:
    """Simulate every grasp (resisted force, shake along y and z, six directions) in one batch.

    The grip: by default every grasp gets the same total normal force, ``grip_force`` N (default
    ``GRIP_FRICTION_MULTIPLE`` times weight / mu), as in the paper's hardware tests; a grasp that needs
    more to balance the weight cannot hold at it. ``squeeze`` instead gives each grasp that multiple of
    its own least balancing force (a weak grasp is then squeezed far harder than a good one).

    Returns a ``SimulationRun`` whose ``result`` is the JSON-ready dict (``backend``, ``axes``,
    ``grasps``: label, quality, axes, max_resisted_force, six_direction_success, contact_forces).
    """
    config = config or ProtocolConfig()
    backend = resolve_backend(backend)
    scene = scene or build_scene_for_mesh(mesh, mu=mu)
    squeeze, grip_force = grip_settings(scene, squeeze, grip_force)
    commands = [command_for(scene, g, squeeze=squeeze, grip_force=grip_force) for g in grasps]
    results, trace, layout, disturbance = run_protocols(
        scene, commands, config, backend=backend, devices=devices, progress=progress
    )
    out_grasps = []
    for grasp, res in zip(grasps, results, strict=True):
        out_grasps.append({"label": grasp.label, "quality": float(grasp.quality), **res})
    result = {
        "backend": backend,
        "axes": list(config.shake_axes),
        "object_mass": scene.object_mass,
        "collision_pieces": scene.n_pieces,
        "mu": scene.mu,
        "timestep": scene.timestep,
        "grip": {"total_normal_force": grip_force, "squeeze": None if grip_force is not None else squeeze},
        "grasps": out_grasps,
    }
    return SimulationRun(result, trace, layout, disturbance, scene, config)


def picture_data(run: SimulationRun):
    """Inputs of ``viz.sim_plots.plot_shake_report``: per grasp its force polytope and shake traces."""
    from patchtree_jax.sim.disturbance import mount_acceleration
    from patchtree_jax.sim.protocols import relative_motion

    disp, angle, _ = relative_motion(run.scene, run.trace, run.config.settle_time)
    slipped = (disp > run.config.slip_distance) | (angle > np.deg2rad(run.config.slip_angle_deg))
    params = run.disturbance.as_dict()
    time = run.trace.time
    accel = np.stack([mount_acceleration(params, np.full(run.disturbance.batch, t)) for t in time], axis=1)
    polytopes, traces = [], []
    for gi, grasp in enumerate(run.result["grasps"]):
        dirs = np.array([f["direction"] for f in grasp["max_resisted_force"]])
        forces = np.array([f["force"] for f in grasp["max_resisted_force"]])
        polytopes.append(
            (f"{grasp['label']} (q={grasp['quality']:.3f}): resisted forces", dirs * forces[:, None])
        )
        rows = []
        shake_rows = np.nonzero((run.layout.grasp == gi) & (run.layout.kind == 1))[0]
        for row, axis in zip(shake_rows, grasp["axes"], strict=True):
            along = accel[row] @ run.layout.direction[row]
            lo, hi = axis["max_held_accel"]
            state = "dropped" if axis["dropped"] else ("slipped" if axis["slipped"] else "held")
            title = f"{grasp['label']}: shake along {axis['axis']} ({state}; held {lo:.2f} / {hi:.2f} m/s²)"
            slip_at = None
            if axis["slipped"]:
                # the same criterion as ``protocols.analyse``: displacement or rotation
                rec = int(np.argmax(slipped[row] & (time >= run.config.settle_time)))
                slip_at = float(time[rec])
            rows.append((title, time, along, disp[row] * 1e3, slip_at))
        traces.append(rows)
    return polytopes, traces


def plan_and_simulate(
    mesh_or_name,
    *,
    fingers: int = 3,
    mu: float = 0.5,
    seed: int = 0,
    ordinary: bool = True,
    config: ProtocolConfig | None = None,
    squeeze: float | None = None,
    grip_force: float | None = None,
    backend: str = "auto",
    devices: int | None = None,
    progress: bool = False,
    optimal: GraspToTest | None = None,
    mesh=None,
    hand_candidates: int = 256,
    kernel: str = "jax",
    exclude_creases: bool = True,
    scale: float | None = None,
    feature_scale: float | None = FEATURE_SCALE_M,
    refine: str | int | float | bool | None = "auto",
):
    """Plan the optimal grasp with the Shadow Hand (unless ``optimal`` is given with its ``mesh``),
    pick an ordinary grasp, and simulate both (``simulate_grasps``: ``squeeze``, ``grip_force``).
    ``hand_candidates``, ``kernel``, ``exclude_creases``, ``scale``, ``feature_scale``, ``refine``: passed
    to ``plan``.
    Returns ``(SimulationRun, PlanResult or None)``."""
    plan_result = None
    if optimal is None:
        from patchtree_jax.search import plan

        plan_result = plan(
            mesh_or_name,
            fingers=fingers,
            mu=mu,
            hand="shadow",
            seed=seed,
            progress=progress,
            hand_candidates=hand_candidates,
            kernel=kernel,
            exclude_creases=exclude_creases,
            scale=scale,
            feature_scale=feature_scale,
            refine=refine,
        )
        if plan_result.hand is None or not plan_result.hand.feasible:
            raise SimulationError(
                f"{mesh_or_name}: none of the {hand_candidates} best force-closure grasps is feasible for "
                "the Shadow Hand, so there is no grasp to simulate (more with --hand-candidates, e.g. 2048)"
            )
        mesh = plan_result.mesh
        optimal = GraspToTest(
            "optimal",
            float(plan_result.quality_gstar),
            plan_result.contact_point,
            plan_result.contact_normal,
            plan_result.hand,
        )
    elif mesh is None:
        raise SimulationError("an explicit optimal grasp needs its mesh")
    grasps = [optimal]
    ordinary_error = None
    if ordinary:
        from patchtree_jax.sim.ordinary import ordinary_grasp

        try:
            pick = ordinary_grasp(
                mesh, fingers=len(optimal.points), mu=mu, seed=seed, exclude_quality_above=optimal.quality,
                exclude_creases=exclude_creases,
            )  # fmt: skip
            grasps.append(GraspToTest("ordinary", pick.quality, pick.points, pick.normals, pick.hand))
        except SimulationError as exc:  # the optimal grasp is still tested; the reason is reported
            ordinary_error = str(exc)
    run = simulate_grasps(
        mesh,
        grasps,
        mu=mu,
        config=config,
        squeeze=squeeze,
        grip_force=grip_force,
        backend=backend,
        devices=devices,
        progress=progress,
    )
    if ordinary_error is not None:
        run.result["ordinary_error"] = ordinary_error
    return run, plan_result
