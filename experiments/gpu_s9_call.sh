# Ninth session, one call (run: `bash experiments/gpu_s9_call.sh`, carry .whl, which must also hold the
# eighth session's kernel: `git show 1c959d9:patchtree_jax/grasp/epa_kernel.cu > .whl/k_s8.cu`): the
# pair-rotation quick exit against the eighth session's kernel, same run (ab_cuda: m = 3 exact warp
# driver, m = 3 and m = 4 k = 8 thread driver), the fused CUDA kernel against the fused C++ build on the
# same grasps (check_backends), and the benchmark: m = 3 to 10^7 grasps, m = 4 and 5 to 10^6.
source experiments/gpu_setup.sh || exit 1
K=patchtree_jax/grasp/epa_kernel.cu
A=.whl/k_s8.cu,$K
step 100 ab_m3_exact python3 experiments/ab_cuda.py --sources $A --m 3 --cone exact --launch 128,4,warp
step 80 ab_m3_k8 python3 experiments/ab_cuda.py --sources $A --m 3 --cone 8 --launch 128,4
step 80 ab_m4_k8 python3 experiments/ab_cuda.py --sources $A --batch 500000 --m 4 --cone 8 --launch 128,4
step 150 check python3 experiments/check_backends.py --batch 20000 --platforms cuda+cuda,cpu+c
step 130 bench_m3 python3 experiments/bench_quality.py --backends cuda --ms 3 --max-batch 10000000
step 100 bench_m45 python3 experiments/bench_quality.py --backends cuda --ms 4,5 --max-batch 1000000
ls -la "$OUT"
