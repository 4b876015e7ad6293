"""``patchtree batch FOLDER --out results.jsonl``: plan (and optionally shake) every mesh in a folder."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from patchtree_jax.batch import BatchInterrupted, BatchOptions, run_batch, summary_dict
from patchtree_jax.cli import add_surface_flags, refine_option
from patchtree_jax.commands.plan import add_search_options
from patchtree_jax.errors import ParameterError


def register(subparsers: Any) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "batch",
        help="plan every mesh in a folder, one JSON line per object (resumable)",
        description=(
            "Plan (and with --shake, shake-test) every mesh file in FOLDER. One JSON line per object is "
            "appended to --out as it finishes; rerunning skips objects already there (failed and "
            "timed-out ones too, unless --retry-failed). Failures are recorded per object and do not "
            "stop the run. With --time-limit, an object that runs longer is recorded as "
            '"status": "timeout" and its worker is stopped (the local worker process is terminated '
            "and replaced; a Ray task is cancelled with force=True, which kills its worker)."
        ),
    )
    parser.add_argument("folder", help="folder of mesh files (.obj .stl .ply .off .glb .gltf)")
    parser.add_argument("--out", required=True, help="results file (JSON lines), appended to")
    parser.add_argument("--fingers", type=int, default=3, help="number of fingers m (3 to 5)")
    parser.add_argument("--mu", type=float, default=0.5, help="friction coefficient")
    parser.add_argument(
        "--hand",
        choices=("none", "shadow"),
        default=None,
        help="kinematic feasibility check (default none; shadow with --shake, which needs the hand)",
    )
    parser.add_argument("--cone", default="exact", help="'exact' or the number of cone edges k")
    parser.add_argument("--scale", type=float, default=None, help="scale applied to every mesh")
    add_surface_flags(parser)
    parser.add_argument("--shake", action="store_true", help="also run the (quick) shake test per object")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--leaf-budget", type=int, default=None, help="leaves the default tree thresholds aim at"
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes (1: in-process, or one child process with --time-limit; not with --ray)",
    )
    parser.add_argument("--devices", type=int, default=None, help="JAX devices to shard kernel batches over")
    add_search_options(parser)
    parser.add_argument("--recursive", action="store_true", help="search FOLDER recursively")
    parser.add_argument(
        "--retry-failed",
        action="store_true",
        help="rerun objects recorded as failed or timed out (by default every recorded object is done)",
    )
    parser.add_argument(
        "--time-limit",
        metavar="SECONDS",
        type=float,
        default=None,
        help=(
            "stop an object after SECONDS and record it as a timeout (default: no limit, since an object "
            "takes from 20 s to over 20 minutes on a 2-core CPU; a worker's first object includes "
            "compiling the kernels). Locally timed from when a started worker gets the object; "
            "on Ray from submission, with at most as many tasks in flight as the cluster has CPUs"
        ),
    )
    parser.add_argument(
        "--ray",
        metavar="ADDRESS",
        default=None,
        help="fan objects out over a Ray cluster ('auto', 'ray://host:port', or 'local' to start one); "
        "not with --workers: the cluster's CPUs decide how many objects run at once",
    )
    return parser


def run(args: argparse.Namespace) -> dict[str, Any]:
    cone: str | int = args.cone
    if cone != "exact":
        try:
            cone = int(cone)
        except ValueError as error:
            raise ParameterError(f"--cone must be 'exact' or an integer, not {args.cone!r}") from error
    if args.time_limit is not None and not (math.isfinite(args.time_limit) and args.time_limit > 0):
        raise ParameterError(f"--time-limit must be a positive number of seconds, not {args.time_limit}")
    options = BatchOptions(
        fingers=args.fingers,
        mu=args.mu,
        hand=args.hand or ("shadow" if args.shake else "none"),
        cone=cone,
        shake=args.shake,
        scale=args.scale,
        feature_scale=args.feature_scale,
        refine=refine_option(args),
        exclude_creases=args.exclude_creases,
        seed=args.seed,
        devices=args.devices,
        leaf_budget=args.leaf_budget,
        kernel=args.kernel,
        hand_candidates=args.hand_candidates,
    )
    try:
        summary = run_batch(
            args.folder,
            args.out,
            options,
            workers=args.workers,
            ray_address=args.ray,
            recursive=args.recursive,
            retry_failed=args.retry_failed,
            time_limit=args.time_limit,
            progress=not args.quiet,  # a bar on stderr, as the other commands: stdout holds the result
        )
    except BatchInterrupted as interrupted:
        recorded = ""
        if interrupted.summary is not None:
            done = interrupted.summary
            recorded = (
                f" after recording {done.ok + done.failed} objects ({done.ok} ok, {done.failed} failed)"
            )
        print(
            f"patchtree batch: stopped by {interrupted.name}{recorded}; the workers are stopped and "
            f"{args.out} holds whole lines only: rerun the same command to resume",
            file=sys.stderr,
        )
        raise SystemExit(128 + interrupted.signum) from None  # the shell's code for death by that signal
    return summary_dict(summary)
