# One device call that measures the fused CUDA quality kernel (backend="cuda"), in priority order, each
# step bounded and its output kept under $OUT as it goes (run: `bash experiments/gpu_fused_call.sh`,
# carry .whl).  About 7 minutes at most; the first two steps alone answer the 10^7 grasps/s question.
STEP_TAIL=40
source experiments/gpu_setup.sh || exit 1
step 150 bench_cuda_m3 python3 experiments/bench_quality.py --backends cuda --ms 3 --max-batch 10000000
step 60 check_cuda_vs_c python3 experiments/check_backends.py --batch 20000 --platforms cuda+cuda,cpu+c
step 90 tune_cuda python3 experiments/tune_cuda.py --batch 1000000
step 60 bench_jax_m3 python3 experiments/bench_quality.py --backends jax --ms 3 --cones exact --max-batch 1000000
step 60 bench_cuda_m45 python3 experiments/bench_quality.py --backends cuda --ms 4,5 --max-batch 1000000
