# Ninth session, the call that fits the device time left after failed starts (run: `bash
# experiments/gpu_s9b_call.sh`, carry .whl with .whl/k_s8.cu = `git show
# 1c959d9:patchtree_jax/grasp/epa_kernel.cu`): the pair-rotation exit against the eighth session's
# kernel, same run (ab_cuda: m = 3 exact warp driver, m = 3 k = 8 thread driver; their outputs compared
# grasp by grasp), and the m = 3 exact-cone benchmark to 10^7 grasps.  About 4 minutes.
source experiments/gpu_setup.sh || exit 1
export XLA_PYTHON_CLIENT_PREALLOCATE=false
step() { local secs=$1 name=$2; shift 2; timeout "$secs" "$@" 2>&1 | tee "$OUT/$name.txt" | tail -12; }
K=patchtree_jax/grasp/epa_kernel.cu
A=.whl/k_s8.cu,$K
step 100 ab_m3_exact python3 experiments/ab_cuda.py --sources $A --m 3 --cone exact --launch 128,4,warp
step 70 ab_m3_k8 python3 experiments/ab_cuda.py --sources $A --m 3 --cone 8 --launch 128,4
step 110 bench_m3 python3 experiments/bench_quality.py --backends cuda --ms 3 --cones exact --max-batch 10000000
ls -la "$OUT"
