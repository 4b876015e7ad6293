"""Stored traced programs (``_programs``) on this machine's default JAX backend: a plain ``jax.jit`` run and
two runs with a programs folder, each a fresh process sharing one compilation cache; prints the time of
each run, the files stored, and whether the results are bitwise those of plain ``jax.jit``.

    python experiments/check_stored_programs.py [--batch 4096] [--ms 3,4] [--folder DIR]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_CHILD = """
import json, sys, time
import numpy as np
import jax
jax.config.update("jax_compilation_cache_dir", sys.argv[2])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
from patchtree_jax import _programs
from patchtree_jax.grasp import grasp_quality
sys.path.insert(0, "experiments")
from bench_quality import make_grasps
if sys.argv[1] != "-":
    _programs.set_folder(sys.argv[1])
out = {"backend": jax.default_backend(), "device": str(jax.devices()[0])}
for m in map(int, sys.argv[4].split(",")):
    p, n = make_grasps(np.random.default_rng(m), int(sys.argv[3]), m)
    t0 = time.perf_counter()
    fc, q = grasp_quality(p, n, mu=0.5, rho=0.04, cone="exact")
    out[f"seconds_m{m}"] = time.perf_counter() - t0
    out[f"bits_m{m}"] = np.asarray(q, np.float32).view(np.uint32).tolist()
    out[f"fc_m{m}"] = int(np.asarray(fc).sum())
print(json.dumps(out))
"""


def run(folder: str, cache: str, batch: int, ms: str) -> tuple[dict, float]:
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _CHILD, folder, cache, str(batch), ms],
                          capture_output=True, text=True)  # fmt: skip
    if done.returncode != 0:
        sys.exit(f"check_stored_programs: the child failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1]), time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--ms", default="3,4")
    ap.add_argument("--folder", default=None, help="work folder (default: a temporary one)")
    args = ap.parse_args(argv)
    work = Path(args.folder or tempfile.mkdtemp(prefix="stored-programs-"))
    cache, programs = str(work / "jax"), str(work / "programs")
    ms = [int(m) for m in args.ms.split(",")]
    plain, t_plain = run("-", cache, args.batch, args.ms)
    rows = [("plain jax.jit (compiles)", plain, t_plain, 0)]
    for label in ("programs stored", "programs loaded"):
        out, t = run(programs, cache, args.batch, args.ms)
        rows.append((label, out, t, len(list(Path(programs).iterdir()))))
    what = f"{args.batch} exact-cone grasps each of m = {args.ms}"
    print(f"backend {plain['backend']}, {plain['device']}, {what}")
    print("| run | process s | " + " | ".join(f"m = {m} s" for m in ms) + " | files | bits as plain jit |")
    print("|---|---:|" + "---:|" * len(ms) + "---:|---|")
    for label, out, t, files in rows:
        same = all(out[f"bits_m{m}"] == plain[f"bits_m{m}"] for m in ms)
        cells = " | ".join(f"{out[f'seconds_m{m}']:.2f}" for m in ms)
        print(f"| {label} | {t:.1f} | {cells} | {files} | {'yes' if same else 'NO'} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
