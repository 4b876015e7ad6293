# One device call for the warp driver of the fused CUDA kernel (PATCHTREE_CUDA_LAUNCH=...,warp) beside
# the thread driver, in priority order, each step bounded and its output kept under $OUT as it goes
# (run: `bash experiments/gpu_warp_call.sh`, carry .whl).  About 7 minutes at most.  The benchmarks use
# the warp launch that ran m = 3 exact cones fastest in the first step.
STEP_TAIL=30
source experiments/gpu_setup.sh || exit 1
step 100 tune_m3 python3 experiments/tune_cuda.py --batch 1000000 --repeats 2 \
  --configs "128,4;128,4,warp;128,8,warp;256,4,warp;64,8,warp"
best=$(python3 - "$OUT/tune_m3.txt" <<'PY'
import sys
rows = [l.split() for l in open(sys.argv[1]) if l.split() and l.split()[0].isdigit()]
warp = [(float(t[5]), t[0], t[1]) for t in rows if len(t) == 8 and t[2] == "warp" and t[7] in ("True", "False")]
print("%s,%s,warp" % max(warp)[1:] if warp else "128,4,warp")
PY
)
echo "warp launch for the benchmarks: $best" | tee "$OUT/launch.txt"
export PATCHTREE_CUDA_LAUNCH=$best
step 60 check_warp python3 experiments/check_backends.py --batch 20000 --platforms cuda+cuda,cpu+c
step 150 bench_warp_m3 python3 experiments/bench_quality.py --backends cuda --ms 3 --max-batch 10000000
step 90 bench_warp_m45 python3 experiments/bench_quality.py --backends cuda --ms 4,5 --max-batch 1000000
