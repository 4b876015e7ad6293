"""``patchtree report MESH --out DIR``: the whole pipeline on one object, as a report folder."""

from __future__ import annotations

import argparse
from typing import Any

from patchtree_jax.commands.plan import add_search_options
from patchtree_jax.commands.shake import add_sim_options, check_sim_options


def register(subparsers: Any) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "report",
        help="plan with the Shadow Hand, run the shake tests, write a report folder",
        description=(
            "Plan the best grasp with the Shadow Hand (patch tree, search, kernels, local moves, IK), "
            "simulate the optimal and an ordinary grasp (resisted force, shake along y and z, six "
            "directions), and write DIR with plan.json, shake.json, pictures, summary.md and index.html."
        ),
    )
    parser.add_argument("mesh", help="mesh file, or a bundled object name (pebble, potato, mouse, ...)")
    parser.add_argument(
        "--out",
        required=True,
        help="report folder: a new one, or one an earlier report wrote (replaced); a folder holding other "
        "files is refused",
    )
    parser.add_argument("--fingers", "-m", type=int, choices=(3, 4, 5), default=3, help="m (default 3)")
    parser.add_argument("--mu", type=float, default=0.5, help="friction coefficient (default 0.5)")
    parser.add_argument("--seed", type=int, default=0, help="seed of planning and of the ordinary grasp")
    parser.add_argument(
        "--backend", choices=("auto", "mjx", "mujoco"), default="auto", help="rollout backend"
    )
    parser.add_argument("--full", action="store_true", help="the full shake protocol (default: quick)")
    add_sim_options(parser)
    add_search_options(parser)
    return parser


def run(args: argparse.Namespace) -> dict[str, Any]:
    from patchtree_jax.cli import refine_option
    from patchtree_jax.report import write_report

    check_sim_options(args)
    return write_report(
        args.mesh,
        args.out,
        fingers=args.fingers,
        mu=args.mu,
        seed=args.seed,
        full=args.full,
        backend=args.backend,
        hand_candidates=args.hand_candidates,
        kernel=args.kernel,
        exclude_creases=args.exclude_creases,
        scale=args.scale,
        feature_scale=args.feature_scale,
        refine=refine_option(args),
        squeeze=args.squeeze,
        grip_force=args.grip_force,
        progress=not args.quiet,
    )
