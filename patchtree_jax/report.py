"""The whole pipeline on one object, written as a report folder a person can open.

``write_report(mesh, out_dir)`` plans the grasp with the Shadow Hand (patch tree, search, kernels,
local moves, batched IK), runs the simulated grasp tests on the optimal and an ordinary grasp (quick
configuration unless ``full``), and writes into ``out_dir``:

- ``plan.json`` (the ``patchtree plan --json`` object) and ``shake.json`` (``patchtree shake --json``);
- ``tree.png`` (e-patches and monotone types), ``grasp.png`` (contacts, normals, friction cones),
  ``hand.png`` (the hand holding the object, offscreen MuJoCo; skipped with a note when no OpenGL
  library is present), ``shake.png`` (force polytopes and acceleration traces);
- ``summary.md`` and ``index.html``: one page with the headline numbers and the pictures.

Everything is written to a temporary folder beside ``out_dir`` first and moved into place at the end,
so a failure leaves no half-written report. An existing ``out_dir`` is replaced only when it is empty or
holds nothing but a previous report's files (``check_report_folder``, before any work).
"""

from __future__ import annotations

import html
import json
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from patchtree_jax.errors import ParameterError, PatchTreeError
from patchtree_jax.plan_options import FEATURE_SCALE_M


def _fmt(value: Any, digits: int = 4) -> str:
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def _quality_text(plan: dict[str, Any], name: str) -> str:
    """A plan's d(G0) or d(G*) (``name`` "g0" or "gstar"), with its bracket where it did not close."""
    text = _fmt(plan[f"quality_{name}"])
    upper = plan.get(f"quality_{name}_upper")
    if plan.get(f"quality_{name}_converged") is False and upper is not None:
        text += f" (certified lower bound; its bracket stayed open, d ≤ {upper:.4f})"
    return text


def _not_as_planned(grasp: dict[str, Any]) -> str:
    """Why a simulated grasp was not executed as planned (the ``executed_as_planned`` conditions of
    ``sim.protocols.run_protocols``): the object slid beyond the slip distance, and/or planned fingers
    carry less than a tenth of their commanded normal force."""
    reasons = []
    slip = grasp["slip_distance_mm"]
    if grasp["settle_displacement_mm"] > slip:
        reasons.append(f"slid over the {slip:.0f} mm slip distance")
    unloaded = grasp["unloaded_fingers"]
    if unloaded:
        verb = "carries" if len(unloaded) == 1 else "carry"
        reasons.append(f"{', '.join(unloaded)} {verb} under a tenth of the commanded force")
    return f"NOT as planned ({'; '.join(reasons)})"


def _summary_rows(plan: dict[str, Any], shake: dict[str, Any]) -> list[tuple[str, str]]:
    rows = [
        ("object", str(plan.get("mesh", ""))),
        ("fingers, friction", f"{len(plan['contacts'])}, μ = {plan.get('mu', 0.5)}"),
        ("e-patches (leaves) t", _fmt(plan["n_leaves"])),
        ("valid leaf tuples", _fmt(plan["tuples_total"])),
        (
            "reached the force-closure test",
            f"{plan['tuples_tested']} ({100 * plan['fraction_tested']:.2f} %)",
        ),
        ("d(G0)", _quality_text(plan, "g0")),
        ("d(G*)", _quality_text(plan, "gstar")),
    ]
    hand = plan.get("hand") or {}
    if hand:
        errors = ", ".join(f"{e:.2f}" for e in hand.get("fingertip_error_mm", []))
        rows.append(
            ("Shadow Hand", f"feasible: {hand.get('feasible')}; fingers {', '.join(hand.get('fingers', []))}")
        )
        rows.append(("fingertip error (mm)", errors))
    for grasp in shake.get("grasps", []):
        axes = "; ".join(
            f"{a['axis']}: held {a['max_held_accel'][0]:.2f} / {a['max_held_accel'][1]:.2f} m/s²"
            # the held extremes are the ramp's peaks passed before the slip: grasps that slip between
            # the same two peaks share them, and the acceleration at the slip tells them apart
            + (f", slipped at {a['accel_at_slip']:.2f}" if a.get("accel_at_slip") is not None else "")
            + (" (dropped)" if a["dropped"] else "")
            for a in grasp["axes"]
        )
        forces = [f["force"] for f in grasp.get("max_resisted_force", [])]
        force_text = f"min {min(forces):.2f} N, max {max(forces):.2f} N" if forces else "-"
        rows.append((f"{grasp['label']} grasp (d = {grasp['quality']:.4f})", axes))
        rows.append((f"{grasp['label']}: resisted force", force_text))
        rows.append((f"{grasp['label']}: six-direction test", str(grasp.get("six_direction_success"))))
        if "settle_displacement_mm" in grasp:
            planned = "as planned" if grasp.get("executed_as_planned") else _not_as_planned(grasp)
            rows.append(
                (
                    f"{grasp['label']}: grasp execution",
                    f"object moved {grasp['settle_displacement_mm']:.1f} mm from its planned pose: {planned}",
                )
            )
    timings = plan.get("timings", {})
    if timings:
        rows.append(("plan timings (s)", ", ".join(f"{k} {v:.2f}" for k, v in timings.items())))
    return rows


def _write_pages(
    folder: Path, rows: list[tuple[str, str]], pictures: list[tuple[str, str]], notes: list[str]
) -> None:
    title = f"patchtree report: {rows[0][1]}"
    md = [f"# {title}", "", "| | |", "|---|---|"]
    md += [f"| {k} | {v} |" for k, v in rows]
    md += [""] + [f"![{caption}]({name})" for name, caption in pictures]
    md += [""] + [f"- {note}" for note in notes]
    md += ["", "Raw results: [plan.json](plan.json), [shake.json](shake.json)."]
    (folder / "summary.md").write_text("\n".join(md) + "\n", encoding="utf-8")
    cells = "\n".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows)
    figures = "\n".join(
        f'<figure><img src="{html.escape(name)}" alt="{html.escape(caption)}">'
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
        for name, caption in pictures
    )
    note_items = "".join(f"<li>{html.escape(n)}</li>" for n in notes)
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }}
table {{ border-collapse: collapse; margin-bottom: 1.5em; }}
th, td {{ text-align: left; padding: 0.25em 0.8em; border-bottom: 1px solid #ddd; vertical-align: top; }}
img {{ max-width: 100%; }} figure {{ margin: 1em 0; }} figcaption {{ color: #555; }}
</style></head><body>
<h1>{html.escape(title)}</h1>
<table>{cells}</table>
{figures}
<ul>{note_items}</ul>
<p>Raw results: <a href="plan.json">plan.json</a>, <a href="shake.json">shake.json</a>.</p>
</body></html>
"""
    (folder / "index.html").write_text(page, encoding="utf-8")


REPORT_FILES = frozenset(
    {"plan.json", "shake.json", "tree.png", "grasp.png", "hand.png", "shake.png", "summary.md", "index.html"}
)
"""What a report folder holds: only a folder of these (or an empty one) is ever replaced."""


def check_report_folder(out_dir: str | os.PathLike[str]) -> Path:
    """The absolute report folder, refused before any work unless replacing it loses nothing of the user's:
    it must not exist, or be empty, or hold only a previous report's files; never the working folder or
    one above it; its parent must exist."""
    given = Path(out_dir)
    target = given.resolve()
    if target.exists() and not target.is_dir():
        raise ParameterError(f"{given}: exists and is not a folder")
    if not target.parent.is_dir():
        raise ParameterError(f"{given}: parent folder {target.parent} does not exist")
    cwd = Path.cwd().resolve()
    if target == cwd or target in cwd.parents or target == target.parent:
        raise ParameterError(f"{given}: is the working folder or above it; give a new folder for the report")
    if target.is_dir():
        foreign = sorted(p.name for p in target.iterdir() if p.name not in REPORT_FILES or not p.is_file())
        if foreign:
            shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
            raise ParameterError(
                f"{given}: holds files that are not a report's ({shown}); it would be replaced, so give "
                "a new or empty folder"
            )
    from patchtree_jax._io import check_writable_folder

    check_writable_folder(target.parent, given)  # the report is written beside it, then moved in place
    return target


def write_report(
    mesh_or_name: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    fingers: int = 3,
    mu: float = 0.5,
    seed: int = 0,
    full: bool = False,
    backend: str = "auto",
    progress: bool = False,
    hand_candidates: int = 256,
    kernel: str = "jax",
    exclude_creases: bool = True,
    scale: float | None = None,
    feature_scale: float | None = FEATURE_SCALE_M,
    refine: str | int | float | bool | None = "auto",
    squeeze: float | None = None,
    grip_force: float | None = None,
) -> dict[str, Any]:
    """Run plan (with the Shadow Hand) and the shake tests on one object; write the report folder.
    ``hand_candidates``: best force-closure grasps the hand IK checks; ``kernel``: the quality kernel's
    backend; ``exclude_creases``: no contacts on sharp edges and corners; ``scale``, ``feature_scale``,
    ``refine``: as in ``plan``; ``squeeze``, ``grip_force``: the grip of the shake tests
    (``simulate_grasps``).

    Returns a dict with the folder, the files written and the headline numbers.
    """
    from patchtree_jax.cli import to_jsonable
    from patchtree_jax.sim.protocols import ProtocolConfig
    from patchtree_jax.sim.simulate import picture_data, plan_and_simulate
    from patchtree_jax.viz.contacts_plot import plot_grasp
    from patchtree_jax.viz.patch_plot import plot_patch_tree
    from patchtree_jax.viz.sim_plots import plot_shake_report

    target = check_report_folder(out_dir)
    parent = target.parent
    started = time.perf_counter()
    config = ProtocolConfig() if full else ProtocolConfig.quick()
    sim, plan_result = plan_and_simulate(
        mesh_or_name,
        fingers=fingers,
        mu=mu,
        seed=seed,
        config=config,
        backend=backend,
        progress=progress,
        hand_candidates=hand_candidates,
        kernel=kernel,
        exclude_creases=exclude_creases,
        scale=scale,
        feature_scale=feature_scale,
        refine=refine,
        squeeze=squeeze,
        grip_force=grip_force,
    )
    plan_json = to_jsonable(plan_result.to_json())
    plan_json.setdefault("mesh", str(mesh_or_name))
    plan_json.setdefault("mu", mu)
    shake_json = to_jsonable(sim.result)
    notes: list[str] = [
        "Shake test configuration: "
        + ("full (Section VI protocol)" if full else "quick (--full for the whole protocol)"),
    ]
    if "ordinary_error" in shake_json:
        notes.append(f"No ordinary grasp was tested: {shake_json['ordinary_error']}")

    work = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=parent))
    try:
        (work / "plan.json").write_text(json.dumps(plan_json, indent=1), encoding="utf-8")
        (work / "shake.json").write_text(json.dumps(shake_json, indent=1), encoding="utf-8")
        pictures: list[tuple[str, str]] = []
        plot_patch_tree(plan_result.mesh, plan_result.tree, work / "tree.png")
        pictures.append(("tree.png", "patch tree: e-patches and monotone patch types"))
        plot_grasp(
            plan_result.mesh,
            plan_result.tree,
            plan_result.contact_point,
            plan_result.contact_normal,
            mu,
            work / "grasp.png",
            title=f"G*: d = {plan_result.quality_gstar:.4f}",
        )
        pictures.append(("grasp.png", "optimal grasp G*: contacts, normals and friction cones"))
        try:
            from patchtree_jax.viz.hand_render import render_hand_grasp

            render_hand_grasp(
                plan_result.hand,
                plan_result.mesh.vertices,
                plan_result.mesh.faces,
                work / "hand.png",
                contacts=plan_result.contact_point,
            )
            pictures.append(("hand.png", "the Shadow Hand holding the object at the IK solution"))
        except (ImportError, PatchTreeError, RuntimeError) as error:  # no OpenGL library here
            notes.append(f"hand picture skipped: {error}")
        polytopes, traces = picture_data(sim)
        plot_shake_report(polytopes, traces, work / "shake.png")
        pictures.append(("shake.png", "resisted-force polytopes and shake traces (optimal and ordinary)"))
        _write_pages(work, _summary_rows(plan_json, shake_json), pictures, notes)
        os.chmod(work, 0o755)
        if target.exists():
            shutil.rmtree(target)
        os.replace(work, target)
    finally:
        if work.exists():
            shutil.rmtree(work, ignore_errors=True)
    files = sorted(p.name for p in target.iterdir())
    return {
        "out": str(target),
        "files": files,
        "quality_g0": plan_json["quality_g0"],
        "quality_gstar": plan_json["quality_gstar"],
        "hand_feasible": bool((plan_json.get("hand") or {}).get("feasible", False)),
        "grasps": [
            {
                "label": g["label"],
                "quality": g["quality"],
                "dropped": [a["dropped"] for a in g["axes"]],
                "six_direction_success": g.get("six_direction_success"),
            }
            for g in shake_json["grasps"]
        ],
        "seconds": round(time.perf_counter() - started, 2),
    }
