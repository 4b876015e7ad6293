# A short device call with the final defaults (warp driver for exact cones, thread driver for k-edge
# cones): the two drivers on m = 3, k = 8, then the m = 3 benchmark to 10^7 grasps (run: `bash
# experiments/gpu_final_call.sh`, carry .whl).  About 3 minutes.
STEP_TAIL=16
source experiments/gpu_setup.sh || exit 1
step 45 tune_m3_k8 python3 experiments/tune_cuda.py --batch 1000000 --repeats 2 --cone 8 --configs "128,4;128,4,warp"
step 150 bench_m3 python3 experiments/bench_quality.py --backends cuda --ms 3 --max-batch 10000000
