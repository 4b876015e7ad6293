"""Fig. 6: optimal vs ordinary grasps under shaking along y and z (potato, mouse, cup).

For each bundled object: plan the optimal 3-finger grasp with the Shadow Hand (mu = 0.5), pick an
ordinary grasp (a random feasible force-closure grasp, seeded), and run the shake test (mount
acceleration A(t) sin(2 pi f t), amplitude growing until the object slips/drops, capped) plus the
resisted-force and six-direction tests in one batch per object. Prints the qualities and the
extreme accelerations held per axis beside the paper's, and saves a picture per object
(polytopes and acceleration-versus-time traces) and the JSON.

    python experiments/fig6_shake.py [--quick] [--backend auto|mjx|mujoco] [--objects potato,mouse,cup]

(``--objects`` also takes mesh files, e.g. ``../shared/meshes/mug.obj``; pictures are named by the stem.)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

#: The paper's Section VI figures: quality and (negative, positive) extreme held accelerations
#: (m/s²) per axis; "drop" gives the acceleration at which the ordinary grasp dropped.
PAPER = {
    "potato": {
        "optimal": {"quality": 0.3556, "y": (-4.3491, 3.2369), "z": (-4.7740, 2.7841)},
        "ordinary": {"quality": 0.1030, "drop": {"y": -3.0721, "z": -1.0863}},
    },
    "mouse": {
        "optimal": {"quality": 0.2476, "y": (-2.9784, 2.3406), "z": (-5.4973, 2.9042)},
        "ordinary": {"quality": 0.0300, "drop": {"y": -3.1268, "z": 2.7251}},
    },
    "cup": {
        "optimal": {"quality": 0.2354, "y": (-3.8418, 3.0503), "z": (-3.8293, 2.7364)},
        "ordinary": {"quality": 0.0467, "drop": {"z": -1.3676}},
    },
}


def paper_cell(name: str, label: str, axis: str) -> str:
    entry = PAPER.get(name, {}).get(label, {})
    if axis in entry:
        lo, hi = entry[axis]
        return f"held {lo:+.2f}/{hi:+.2f}"
    if axis in entry.get("drop", {}):
        return f"dropped at {entry['drop'][axis]:+.2f}"
    return "-"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--backend", default="auto")
    parser.add_argument("--objects", default="potato,mouse,cup")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--outdir", default=str(Path(__file__).parent / "results"))
    args = parser.parse_args(argv)

    from patchtree_jax.sim.protocols import ProtocolConfig
    from patchtree_jax.sim.simulate import picture_data, plan_and_simulate
    from patchtree_jax.viz.sim_plots import plot_shake_report

    outdir = Path(args.outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    config = ProtocolConfig.quick() if args.quick else ProtocolConfig()
    header = (
        f"{'object':<8} {'grasp':<9} {'quality':>8} {'paper q':>8} {'axis':>4} {'held neg/pos (m/s²)':>22} "
        f"{'slip at':>8} {'dropped':>7} {'settle mm':>9} {'as planned':>10}  paper"
    )
    lines = [
        f"fig6_shake: shake cap {config.shake_max} m/s², {config.shake_freq} Hz, slip 5 mm / 10°, "
        f"backend {args.backend}, load average {os.getloadavg()[0]:.1f} at start",
        header,
    ]
    print(*lines, sep="\n", flush=True)
    results = {}
    for source in args.objects.split(","):
        name = Path(source).stem  # a bundled asset's name, or a mesh file's stem
        t0 = time.perf_counter()
        run, _ = plan_and_simulate(source, seed=args.seed, config=config, backend=args.backend, progress=True)
        results[name] = run.result
        for grasp in run.result["grasps"]:
            paper_q = PAPER.get(name, {}).get(grasp["label"], {}).get("quality", float("nan"))
            for axis in grasp["axes"]:
                lo, hi = axis["max_held_accel"]
                slip = axis["accel_at_slip"]
                slip_text = "-" if slip is None else f"{slip:+.2f}"
                lines.append(
                    f"{name:<8} {grasp['label']:<9} {grasp['quality']:>8.4f} {paper_q:>8.4f} "
                    f"{axis['axis']:>4} "
                    f"{lo:>+10.2f} / {hi:<+9.2f} {slip_text:>8} "
                    f"{str(axis['dropped']):>7} {grasp['settle_displacement_mm']:>9.1f} "
                    f"{'yes' if grasp['executed_as_planned'] else 'no':>10}  "
                    f"{paper_cell(name, grasp['label'], axis['axis'])}"
                )
                print(lines[-1], flush=True)
        polytopes, traces = picture_data(run)
        plot_shake_report(polytopes, traces, outdir / f"fig6_{name}.png")
        print(
            f"  ({name}: {time.perf_counter() - t0:.1f} s, backend {run.result['backend']})", file=sys.stderr
        )
    lines.append(f"load average {os.getloadavg()[0]:.1f} at the end")
    print(lines[-1], flush=True)
    suffix = "_quick" if args.quick else ""
    (outdir / f"fig6_shake{suffix}.json").write_text(json.dumps(results, indent=1))
    (outdir / f"fig6_shake{suffix}.txt").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
