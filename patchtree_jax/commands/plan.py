"""``patchtree plan MESH``: the best m-finger grasp through the patch tree (paper Section V)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from patchtree_jax.cli import add_crease_flag, add_surface_flags
from patchtree_jax.commands.arg_types import negative_expr, positive_expr, positive_int
from patchtree_jax.sphere.solids import SOLIDS


def _cone(text: str) -> str | int:
    if text.strip().lower() == "exact":
        return "exact"
    try:
        k = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"cone must be 'exact' or an edge count >= 3, got {text!r}"
        ) from None
    if k < 3:
        raise argparse.ArgumentTypeError(f"a linearised cone needs at least 3 edges, got {k}")
    return k


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "plan",
        help="plan the best m-finger grasp: tree, stack search with quick rejection, kernels, local moves",
        description=(
            "Build the patch tree, search valid finger placements with the quick rejection test "
            "(Section V-B/C), evaluate the surviving leaf tuples on their e-regions' innermost vertices "
            "with batched force-closure and Ferrari-Canny kernels (G0), and improve G0 by local moves "
            "inside the e-regions (G*, Section V-D). Thresholds default to delta_g = pi/5 and the finest "
            "delta_tau = c*rho (c = 0.5 .. 5) giving at most --leaf-budget leaves."
        ),
    )
    parser.add_argument("mesh", help="mesh file, or a bundled object name (pebble, potato, mouse, mug, ...)")
    parser.add_argument("--fingers", "-m", type=int, default=3, choices=(3, 4, 5), help="m (default 3)")
    parser.add_argument("--mu", type=float, default=0.5, help="friction coefficient (default 0.5)")
    parser.add_argument(
        "--hand",
        choices=("none", "shadow"),
        default="shadow",
        help="'shadow' (default): only grasps the Shadow Hand reaches (batched IK, best first); "
        "'none': any force-closure grasp (kernels only, much faster)",
    )
    parser.add_argument(
        "--delta-g",
        type=positive_expr,
        default=None,
        help="tree threshold, sr (default pi/5, coarser where no --delta-tau fits the leaf budget)",
    )
    parser.add_argument(
        "--delta-tau",
        type=positive_expr,
        default=None,
        help="tree threshold, m of torque (default: c*rho, auto)",
    )
    parser.add_argument(
        "--solid",
        default=None,
        choices=SOLIDS,
        help="tetrahedron, octahedron or icosahedron (default: the icosahedron, or a coarser solid where "
        "its trees exceed the leaf budget)",
    )
    parser.add_argument("--kappa-max", type=negative_expr, default=None, help="fingertip curvature, 1/m, < 0")
    parser.add_argument("--cone", type=_cone, default="exact", help="'exact' (default) or an edge count")
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the local moves' finger order (default 0)"
    )
    parser.add_argument("--scale", type=float, default=None, help="factor applied to the file's coordinates")
    add_surface_flags(parser)
    parser.add_argument(
        "--rejection",
        choices=("paper", "friction", "none"),
        default="paper",
        help="quick test: the paper's (default), the friction-aware conservative one, or none",
    )
    parser.add_argument(
        "--leaf-budget", type=positive_int, default=None, help="leaves the default thresholds aim at"
    )
    parser.add_argument(
        "--max-evaluations", type=positive_int, default=None, help="stop after this many leaf tuples"
    )
    parser.add_argument(
        "--png",
        default=None,
        help="PNG of the patch-coloured mesh with contacts, normals and friction cones; with --hand shadow "
        "the hand holding the object (the contacts picture then goes to <name>_contacts.png)",
    )
    add_search_options(parser)
    parser.add_argument("--out", default=None, help="write the plan as JSON to this file")
    return parser


def add_search_options(parser: argparse.ArgumentParser) -> None:
    """``--hand-candidates N``, ``--kernel`` and ``--crease-contacts``: the planner's ``hand_candidates``,
    ``kernel`` and ``exclude_creases`` (plan, shake, report and batch share them)."""
    add_crease_flag(parser, planner=True)
    parser.add_argument(
        "--kernel",
        choices=("jax", "c", "cuda"),
        default="jax",
        help="quality kernel: jax (XLA, default), c (fused C++, compiled at first use), cuda (CuPy, GPU)",
    )
    parser.add_argument(
        "--hand-candidates",
        type=positive_int,
        default=256,
        help="best force-closure grasps the Shadow Hand IK checks, best first (default 256; more for "
        "objects whose best grasps are out of the hand's reach)",
    )


def run(args: argparse.Namespace) -> dict[str, Any]:
    from patchtree_jax._io import check_output_path, staged_outputs
    from patchtree_jax.cli import refine_option, to_jsonable
    from patchtree_jax.search import plan

    check_output_path(args.png, ".png")  # before the planning, and before any file is written
    check_output_path(args.out, inputs=(args.mesh,))
    if args.out and args.png:  # the JSON would silently replace the picture (or the hand's contacts one)
        from patchtree_jax.errors import ParameterError

        png = Path(args.png).resolve()
        hand_png = png.with_name(f"{png.stem}_contacts{png.suffix}")
        pictures = {png, hand_png} if args.hand == "shadow" else {png}
        if Path(args.out).resolve() in pictures:
            raise ParameterError(f"{args.out}: is also a picture's path (--png); give the plan another name")

    result = plan(
        args.mesh,
        fingers=args.fingers,
        mu=args.mu,
        hand=args.hand,
        delta_g=args.delta_g,
        delta_tau=args.delta_tau,
        solid=args.solid,
        kappa_max=args.kappa_max,
        exclude_creases=args.exclude_creases,
        cone=args.cone,
        seed=args.seed,
        scale=args.scale,
        feature_scale=args.feature_scale,
        refine=refine_option(args),
        rejection=args.rejection,
        leaf_budget=args.leaf_budget,
        max_evaluations=args.max_evaluations,
        hand_candidates=args.hand_candidates,
        kernel=args.kernel,
        progress=not getattr(args, "quiet", False),
    )
    out = result.to_json()
    with staged_outputs() as stage:  # the pictures and the plan JSON, all or none
        if args.png:
            out["png"] = _write_pictures(result, Path(args.png), stage, out)
        if args.out:
            stage.path(args.out).write_text(json.dumps(to_jsonable(out), indent=1))
            out["out"] = str(args.out)
    return out


def _write_pictures(result, png: Path, stage, out: dict[str, Any]) -> list[str]:
    """The hand holding the object at ``png`` and the contacts picture beside it (when offscreen GL is
    unavailable the contacts picture takes ``png`` and ``out["hand_png_error"]`` says why), written
    through ``stage``; returns the paths."""
    from patchtree_jax.viz.contacts_plot import plot_grasp

    written = []
    contacts_png = png
    if result.hand is not None:
        hand_tmp = stage.path(png)
        try:
            from patchtree_jax.viz.hand_render import render_hand_grasp

            render_hand_grasp(
                result.hand, result.mesh.vertices, result.mesh.faces, hand_tmp, contacts=result.contact_point
            )
            written.append(str(png))
            contacts_png = png.with_name(f"{png.stem}_contacts{png.suffix or '.png'}")
        except Exception as exc:  # GL backends fail in many ways (import, context, driver)
            stage.drop(hand_tmp)
            out["hand_png_error"] = f"{type(exc).__name__}: {exc}"
    plot_grasp(
        result.mesh,
        result.tree,
        result.contact_point,
        result.contact_normal,
        result.mu,
        stage.path(contacts_png),
        title=f"G*: d = {result.quality_gstar:.4f} ({result.fingers} fingers)",
    )
    written.append(str(contacts_png))
    return written
