"""``patchtree plan MESH``: the best m-finger grasp through the patch tree (paper Section V)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from patchtree_jax.cli import add_crease_flag, add_feature_scale_flag
from patchtree_jax.commands.tree import _float_expr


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


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {value}")
    return value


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
    parser.add_argument("--delta-g", type=_float_expr, default=None, help="tree threshold, sr (default pi/5)")
    parser.add_argument(
        "--delta-tau",
        type=_float_expr,
        default=None,
        help="tree threshold, m of torque (default: c*rho, auto)",
    )
    parser.add_argument(
        "--solid",
        default=None,
        help="tetrahedron, octahedron or icosahedron (default: the icosahedron, or a coarser solid where "
        "its trees exceed the leaf budget)",
    )
    parser.add_argument("--kappa-max", type=_float_expr, default=None, help="fingertip curvature, 1/m, < 0")
    parser.add_argument("--cone", type=_cone, default="exact", help="'exact' (default) or an edge count")
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the local moves' finger order (default 0)"
    )
    parser.add_argument("--scale", type=float, default=None, help="factor applied to the file's coordinates")
    add_feature_scale_flag(parser)
    parser.add_argument(
        "--rejection",
        choices=("paper", "friction", "none"),
        default="paper",
        help="quick test: the paper's (default), the friction-aware conservative one, or none",
    )
    parser.add_argument(
        "--leaf-budget", type=_positive_int, default=None, help="leaves the default thresholds aim at"
    )
    parser.add_argument(
        "--max-evaluations", type=_positive_int, default=None, help="stop after this many leaf tuples"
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
        type=_positive_int,
        default=256,
        help="best force-closure grasps the Shadow Hand IK checks, best first (default 256; more for "
        "objects whose best grasps are out of the hand's reach)",
    )


def run(args: argparse.Namespace) -> dict[str, Any]:
    from patchtree_jax._io import atomic_output, check_output_path
    from patchtree_jax.cli import to_jsonable
    from patchtree_jax.search import plan

    check_output_path(args.png, ".png")  # before the planning, and before any file is written
    check_output_path(args.out, inputs=(args.mesh,))
    if args.out and args.png:  # the JSON would silently replace the picture (or the hand's contacts one)
        from pathlib import Path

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
        rejection=args.rejection,
        leaf_budget=args.leaf_budget,
        max_evaluations=args.max_evaluations,
        hand_candidates=args.hand_candidates,
        kernel=args.kernel,
        progress=not getattr(args, "quiet", False),
    )
    out = result.to_json()
    if args.png:
        from pathlib import Path

        from patchtree_jax.viz.contacts_plot import plot_grasp

        png = Path(args.png)
        written = []
        contacts_png = png
        if result.hand is not None:
            # the hand holding the object (issue 6) goes to --png, the contacts picture beside it; when
            # offscreen GL is unavailable the contacts picture takes --png and the reason is reported
            try:
                from patchtree_jax.viz.hand_render import render_hand_grasp

                render_hand_grasp(
                    result.hand, result.mesh.vertices, result.mesh.faces, png, contacts=result.contact_point
                )
                written.append(str(png))
                contacts_png = png.with_name(f"{png.stem}_contacts{png.suffix or '.png'}")
            except Exception as exc:  # GL backends fail in many ways (import, context, driver)
                out["hand_png_error"] = f"{type(exc).__name__}: {exc}"
        plot_grasp(
            result.mesh,
            result.tree,
            result.contact_point,
            result.contact_normal,
            result.mu,
            contacts_png,
            title=f"G*: d = {result.quality_gstar:.4f} ({result.fingers} fingers)",
        )
        written.append(str(contacts_png))
        out["png"] = written
    if args.out:
        with atomic_output(args.out) as tmp:
            tmp.write_text(json.dumps(to_jsonable(out), indent=1))
        out["out"] = str(args.out)
    return out
