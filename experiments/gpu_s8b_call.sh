# Eighth session, second call (run: `bash experiments/gpu_s8b_call.sh`, carry .whl, which must also hold
# the kernels compared: .whl/k_base.cu = `git show 08be22b:patchtree_jax/grasp/epa_kernel.cu` (before
# this session's kernel changes) and .whl/k_cold.cu (that one with settle_plane out of line only)):
# the kernel A/B same run (ab_cuda: m = 3 exact warp driver, m = 3 k = 8 thread driver, m = 5 exact),
# the host phases of evaluate(backend="cuda") (bench_e2e_cuda), and the benchmark: m = 3 to 10^7
# grasps, m = 4 and 5 to 10^6.
source experiments/gpu_setup.sh || exit 1
K=patchtree_jax/grasp/epa_kernel.cu
step 100 ab_m3_exact python3 experiments/ab_cuda.py --sources .whl/k_base.cu,.whl/k_cold.cu,$K --m 3 --cone exact --launch 128,4,warp
step 80 ab_m3_k8 python3 experiments/ab_cuda.py --sources .whl/k_base.cu,$K --m 3 --cone 8 --launch 128,4
step 80 ab_m5_exact python3 experiments/ab_cuda.py --sources .whl/k_base.cu,$K --batch 300000 --m 5 --cone exact --launch 128,4,warp
step 70 e2e_m3 python3 experiments/bench_e2e_cuda.py --batch 1000000 --m 3 --cone exact --repeats 3 --chunks 131072,262144
step 120 bench_m3 python3 experiments/bench_quality.py --backends cuda --ms 3 --max-batch 10000000
step 120 bench_m45 python3 experiments/bench_quality.py --backends cuda --ms 4,5 --max-batch 1000000
ls -la "$OUT"
