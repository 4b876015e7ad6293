"""Where torques dwarf forces: the fused C++ kernel in float32 against its float64 build.

Grasps of 3 contacts at distance R from the centre with rho = 1 (so |p| / rho = R) and normals 0.3 off
radial (2,000 a row, seed 1).  For each R: the float32 floor (256 eps times the bound on the largest wrench
norm of ``quality.wrench_floor_fraction``), the float32 qualities above the float64 ones by more than that
floor, the largest relative over-score among grasps of float64 quality above ten floors, and the
force-closure verdicts that disagree there.  The kernels are called directly (``native.evaluate_native``),
without the float64 guard of ``grasp_quality``.

``python experiments/torque_floor.py [--out FILE]``
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from patchtree_jax.grasp import native

RADII = (1, 3, 10, 30, 100, 300, 1000)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grasps", type=int, default=2000)
    parser.add_argument("--out", default=None, help="also write the table to this file")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    rng = np.random.default_rng(1)
    b, m, mu = args.grasps, 3, 0.5
    d = rng.normal(size=(b, m, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    nrm = d + 0.3 * rng.normal(size=d.shape)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    lines = [
        "| cone | R = abs(p) / rho | float32 floor (median) | over-scores beyond the floor | largest "
        "over-score (q64 > 10 floors) | verdicts that disagree (q64 > 10 floors) | float32 converged |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for cone in ("exact", 8):
        for radius in RADII:
            p = d * radius
            kw = dict(
                cone=cone, tol=1e-4, max_iter=64 if cone == "exact" else 40, sign_only=False, backend="c"
            )
            mus, rhos = np.full(b, mu), np.ones(b)
            o32 = native.evaluate_native(
                p.astype(np.float32),
                nrm.astype(np.float32),
                mus,
                rhos,
                dtype=np.float32,
                redo_float64=False,
                **kw,
            )
            o64 = native.evaluate_native(p, nrm, mus, rhos, dtype=np.float64, **kw)
            q32, q64 = o32["quality"].astype(np.float64), o64["quality"]
            pp = (p**2).sum(-1)
            pn = (p * nrm).sum(-1)
            scale = (np.sqrt(1 + np.maximum(pp - pn**2, 0)) + mu * np.sqrt(1 + pp)).max(1)
            floor = 256 * np.finfo(np.float32).eps * scale
            both = o32["converged"] & o64["converged"]
            clear = both & (q64 > 10 * floor)
            beyond = int(np.sum(both & (q32 - q64 > floor)))
            over = float(np.max((q32 - q64)[clear] / q64[clear])) if clear.any() else float("nan")
            disagree = int(np.sum((o32["force_closure"] != o64["force_closure"]) & (q64 > 10 * floor)))
            lines.append(
                f"| {cone} | {radius} | {np.median(floor):.1e} | {beyond} | {over:+.1e} | {disagree} | "
                f"{o32['converged'].mean():.3f} |"
            )
            print(lines[-1], flush=True)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
