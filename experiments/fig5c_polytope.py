"""Fig. 5(c): polytopes of the maximum forces resisted by the optimal grasps (pebble, potato, mouse).

Per object: plan the optimal 3-finger Shadow Hand grasp (mu = 0.5), execute it with contact
forces initialised to balance gravity (squeeze 2, see ``sim.controller``) under joint impedance,
push the object along 26 directions with a linearly growing force until it slips (> 5 mm or > 10°
relative to the palm) and record the largest force held; plot the convex hull of these force
vectors. Prints the per-object extremes, how far the object moved from its planned pose while the
grasp settled ("settle mm") and the total fingertip normal force then ("tip N"), and saves
``results/fig5c_polytopes.png`` and the JSON.

    python experiments/fig5c_polytope.py [--quick] [--backend auto|mjx|mujoco]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--backend", default="auto")
    parser.add_argument("--objects", default="pebble,potato,mouse")
    parser.add_argument("--outdir", default=str(Path(__file__).parent / "results"))
    args = parser.parse_args(argv)

    from scipy.spatial import ConvexHull

    from patchtree_jax.sim.protocols import ProtocolConfig
    from patchtree_jax.sim.simulate import plan_and_simulate
    from patchtree_jax.viz.sim_plots import plot_polytopes

    outdir = Path(args.outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    config = ProtocolConfig.quick() if args.quick else ProtocolConfig()
    lines = [
        f"fig5c_polytope: {config.n_directions} directions, ramp {config.force_rate:.1f} N/s, "
        f"slip 5 mm / 10°, backend {args.backend}, load average {os.getloadavg()[0]:.1f} at start",
        f"{'object':<8} {'quality':>8} {'mass kg':>8} {'min N':>7} {'max N':>7} {'mean N':>7} "
        f"{'hull vol N³':>11} {'settle mm':>9} {'tip N':>6}",
    ]
    print(*lines, sep="\n", flush=True)
    panels, out = [], {}
    for name in args.objects.split(","):
        run, _ = plan_and_simulate(
            name, ordinary=False, config=config, squeeze=2.0, backend=args.backend, progress=True
        )
        grasp = run.result["grasps"][0]
        dirs = np.array([f["direction"] for f in grasp["max_resisted_force"]])
        forces = np.array([f["force"] for f in grasp["max_resisted_force"]])
        vectors = dirs * forces[:, None]
        try:
            volume = ConvexHull(np.vstack([vectors, np.zeros((1, 3))])).volume
        except Exception:
            volume = 0.0
        tip = sum(grasp["contact_forces"]["settled_touch_by_finger"])
        lines.append(
            f"{name:<8} {grasp['quality']:>8.4f} {run.result['object_mass']:>8.3f} {forces.min():>7.2f} "
            f"{forces.max():>7.2f} {forces.mean():>7.2f} {volume:>11.3f} "
            f"{grasp['settle_displacement_mm']:>9.1f} {tip:>6.2f}"
        )
        print(lines[-1], flush=True)
        panels.append((f"{name} (q = {grasp['quality']:.3f})", vectors))
        out[name] = grasp
    lines.append(f"load average {os.getloadavg()[0]:.1f} at the end")
    print(lines[-1], flush=True)
    suffix = "_quick" if args.quick else ""
    plot_polytopes(panels, outdir / f"fig5c_polytopes{suffix}.png")
    (outdir / f"fig5c_polytope{suffix}.json").write_text(json.dumps(out, indent=1))
    (outdir / f"fig5c_polytope{suffix}.txt").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
