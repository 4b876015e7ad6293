"""Compile the fused CUDA kernel with NVRTC (what CuPy's RawModule uses) without a GPU, for every
configuration the backend builds (thread and warp drivers), and print the compiler log: catches
NVRTC-only errors on a machine with no GPU.  Needs a libnvrtc: the CUDA toolkit's, or the
``nvidia-cuda-nvrtc`` wheel's (``--lib PATH``).

    python experiments/check_nvrtc.py [--lib /path/to/libnvrtc.so.13] [--arch sm_90]
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import sys

import numpy as np

from patchtree_jax.grasp.native import SOURCE, _defines, _warp_scratch_bytes

CONFIGS = [
    (m, cone, dt, driver)
    for m in (3, 4, 5)
    for cone in ("exact", 8)
    for dt in (np.float32, np.float64)
    for driver in ("thread", "warp")
]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lib", default=ctypes.util.find_library("nvrtc"), help="libnvrtc shared library")
    ap.add_argument("--arch", default="sm_90")
    args = ap.parse_args(argv)
    if not args.lib:
        print("no libnvrtc found: pass --lib (pip download nvidia-cuda-nvrtc has one)", file=sys.stderr)
        return 2
    lib = ctypes.CDLL(args.lib)
    source = SOURCE.read_bytes()
    failures = 0
    for m, cone, dtype, driver in CONFIGS:
        prog = ctypes.c_void_p()
        lib.nvrtcCreateProgram(ctypes.byref(prog), source, SOURCE.name.encode(), 0, None, None)
        defines = [*_defines(m, cone, np.dtype(dtype)), "-DPT_BLOCK=128", "-DPT_MIN_BLOCKS=1"]
        if driver == "warp":
            defines += ["-DPT_WARP=1", f"-DPT_SCRATCH={_warp_scratch_bytes(m, cone, np.dtype(dtype))}"]
        opts = [b"-std=c++17", f"--gpu-architecture={args.arch}".encode(), *(d.encode() for d in defines)]
        result = lib.nvrtcCompileProgram(prog, len(opts), (ctypes.c_char_p * len(opts))(*opts))
        size = ctypes.c_size_t()
        lib.nvrtcGetProgramLogSize(prog, ctypes.byref(size))
        log = ctypes.create_string_buffer(size.value)
        lib.nvrtcGetProgramLog(prog, log)
        lib.nvrtcDestroyProgram(ctypes.byref(prog))
        status = "ok" if result == 0 else f"FAILED ({result})"
        failures += result != 0
        name = np.dtype(dtype).name
        print(f"m={m} cone={cone} {name} {driver}: {status} {log.value.decode().strip()}")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
