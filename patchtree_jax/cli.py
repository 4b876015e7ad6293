"""The ``patchtree`` command line.

Each sub-command lives in ``patchtree_jax.commands.<name>`` and exposes
``register(subparsers) -> argparse.ArgumentParser`` and ``run(args) -> dict``.
This module only parses, dispatches, prints (human text or one JSON object with
``--json``) and turns every ``PatchTreeError`` into one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import json
import math
import os
import sys
import traceback
from typing import Any

import numpy as np

from patchtree_jax.commands.arg_types import float_expr, negative_expr, positive_expr
from patchtree_jax.errors import PatchTreeError
from patchtree_jax.plan_options import FEATURE_SCALE_M

COMMANDS = ("inspect", "tree", "plan", "shake", "batch", "report")


def add_common_flags(parser: argparse.ArgumentParser) -> None:
    """Flags every command takes: --json, --quiet, --debug."""
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument("--quiet", action="store_true", help="no progress output on stderr")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")


def add_surface_flags(parser: argparse.ArgumentParser) -> None:
    """--feature-scale and --no-refine, for the commands that load a mesh (``load_mesh``'s
    ``feature_scale`` and ``refine``: ``refine_option(args)``)."""
    from patchtree_jax.commands.arg_types import nonnegative_float

    parser.add_argument(
        "--feature-scale",
        type=nonnegative_float,
        default=FEATURE_SCALE_M,
        help="m: on meshes with shorter mean edges, normals and curvature are averaged over this radius "
        f"(default {FEATURE_SCALE_M:g}; 0: as measured)",
    )
    parser.add_argument(
        "--no-refine",
        action="store_true",
        help="keep the file's surface: no Loop subdivision of coarse meshes before curvature",
    )


def refine_option(args: argparse.Namespace) -> str | None:
    """``load_mesh``'s ``refine`` for these arguments (``--no-refine``: None)."""
    return None if args.no_refine else "auto"


def add_crease_flag(parser: argparse.ArgumentParser, *, planner: bool) -> None:
    """The choice whether contacts may sit on sharp edges and corners (``exclude_creases``): the planner's
    commands exclude them unless ``--crease-contacts``; ``tree`` keeps them (the paper's tree) unless
    ``--exclude-creases``. Both set ``args.exclude_creases``."""
    if planner:
        parser.add_argument(
            "--crease-contacts",
            dest="exclude_creases",
            action="store_false",
            help="allow contacts on sharp edges and corners (crease vertices: a face there is more than 25 "
            "deg from the vertex normal, an average of faces far apart; default: excluded)",
        )
    else:
        parser.add_argument(
            "--exclude-creases",
            action="store_true",
            help="leave sharp edges and corners out of the patches, as plan does (default: kept)",
        )


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays and tuples recursively into JSON types (NaN/inf become null)."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        value = float(obj)
        return value if math.isfinite(value) else None
    return obj


def _print_human(result: dict[str, Any], indent: str = "") -> None:
    for key, value in result.items():
        if isinstance(value, dict):
            print(f"{indent}{key}:")
            _print_human(value, indent + "  ")
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            print(f"{indent}{key}:")
            for i, item in enumerate(value):
                print(f"{indent}  [{i}]")
                _print_human(item, indent + "    ")
        else:
            if isinstance(value, float):
                value = f"{value:.6g}"
            print(f"{indent}{key}: {value}")


class _OneLineParser(argparse.ArgumentParser):
    """An argument error is one line on stderr (the DESIGN contract), not the usage block; exit 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="patchtree",
        description="Patch-tree grasp planning on triangle meshes (Jia, Xue, Tang), batched in JAX.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    parser.command_parsers = sub.choices  # name -> the command's parser (its own error line)
    for name in COMMANDS:
        module_name = f"patchtree_jax.commands.{name}"
        if importlib.util.find_spec(module_name) is None:
            continue
        module = importlib.import_module(module_name)
        command_parser = module.register(sub)
        add_common_flags(command_parser)
        command_parser.set_defaults(_run=module.run)
    return parser


def _attach_negative_values(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """``argv`` with ``--opt -pi/5`` written ``--opt=-pi/5`` for the options that take an expression
    (argparse reads a separate ``-pi/5`` as an option, and only plain numbers as negative values; a
    positive-only option then says that the value must be positive)."""
    signed = {
        option
        for command_parser in parser.command_parsers.values()
        for action in command_parser._actions
        if action.type in (float_expr, negative_expr, positive_expr) and action.nargs is None
        for option in action.option_strings
    }
    out: list[str] = []
    i = 0
    while i < len(argv):
        token = argv[i]
        if token in signed and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            try:
                float_expr(argv[i + 1])
            except argparse.ArgumentTypeError:
                pass
            else:
                out.append(f"{token}={argv[i + 1]}")
                i += 2
                continue
        out.append(token)
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    from patchtree_jax._gl import choose_offscreen_gl, gl_note

    choose_offscreen_gl()  # before any command imports mujoco
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args, unknown = parser.parse_known_args(_attach_negative_values(parser, argv))
    if unknown:  # said by the command's parser: "patchtree plan: error: ... (see patchtree plan --help)"
        parser.command_parsers[args.command].error(f"unrecognized arguments: {' '.join(unknown)}")
    if gl_note() and not args.quiet:  # a MUJOCO_GL whose library does not load: said once, on stderr
        print(f"patchtree {args.command}: note: {gl_note()}", file=sys.stderr)
    from patchtree_jax._cache import cache_limit_bytes, prune_package_caches
    from patchtree_jax._jax_config import enable_persistent_cache

    try:
        prune_package_caches(cache_limit_bytes())  # a bad PATCHTREE_JAX_CACHE_MAX_MB is one line
        enable_persistent_cache()  # before the command
        # Library chatter (e.g. mujoco.mjx's notices about optional backends) goes to stderr, so
        # that stdout holds only the result (one JSON object with --json); --quiet drops it.
        with contextlib.ExitStack() as stack:
            chatter = stack.enter_context(open(os.devnull, "w")) if args.quiet else sys.stderr
            stack.enter_context(contextlib.redirect_stdout(chatter))
            result = args._run(args)
    except PatchTreeError as error:
        if args.debug:
            traceback.print_exc()
        print(f"patchtree {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"patchtree {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as error:  # an internal failure: still one line unless --debug
        if args.debug:
            traceback.print_exc()
        hint = "" if args.debug else " (rerun with --debug)"
        message = f"internal error: {type(error).__name__}: {error}{hint}"
        print(f"patchtree {args.command}: {message}", file=sys.stderr)
        return 1
    try:
        if args.json:
            print(json.dumps(to_jsonable(result)))
        else:
            _print_human(to_jsonable(result))
        sys.stdout.flush()
    except BrokenPipeError:  # `patchtree plan mug | head`: the reader is gone, nothing is left to say
        with contextlib.suppress(OSError, ValueError):  # no traceback at exit when Python flushes again
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as a shell reports a command killed by its broken pipe
    return 0


if __name__ == "__main__":
    sys.exit(main())
