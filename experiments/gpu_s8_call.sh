# Eighth session, one call (run: `bash experiments/gpu_s8_call.sh`, carry .whl, which must also hold the
# seventh session's kernel with the CUDA walk passes: `git show 116833d:patchtree_jax/grasp/epa_kernel.cu
# > .whl/k_s7p.cu`): the end-to-end split of evaluate(backend="cuda") with the streamed launches
# (bench_e2e_cuda: chunk sizes, one launch, the kernel alone), launch configurations and shared-memory
# carve-outs of the warp driver (tune_cuda), the k = 8 thread driver's walk order against the seventh
# session's passes (ab_cuda), and the m = 3 benchmark to 10^7 grasps.  About 8 minutes.
source experiments/gpu_setup.sh || exit 1
K=patchtree_jax/grasp/epa_kernel.cu
step 100 e2e_m3 python3 experiments/bench_e2e_cuda.py --batch 1000000 --m 3 --cone exact --repeats 3
step 170 tune_m3 python3 experiments/tune_cuda.py --batch 1000000 --m 3 --cone exact --repeats 3 \
  --configs "128,4,warp;128,4,warp,28;128,4,warp,44;128,4,warp,100;128,5,warp;128,6,warp;256,2,warp;64,8,warp"
step 70 ab_m3_k8 python3 experiments/ab_cuda.py --sources .whl/k_s7p.cu,$K --m 3 --cone 8 --launch 128,4
step 180 bench_m3 python3 experiments/bench_quality.py --backends cuda --ms 3 --max-batch 10000000
ls -la "$OUT"
