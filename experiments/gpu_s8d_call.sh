# Eighth session, fourth call (run: `bash experiments/gpu_s8d_call.sh`, carry .whl): the host phases of
# evaluate(backend="cuda") with the flags unpacked as launches come back and the launches ramping down
# (bench_e2e_cuda at 10^6 and 10^7 grasps, with inputs already on the GPU), and the m = 3 benchmark to
# 10^7 grasps.
STEP_TAIL=14
source experiments/gpu_setup.sh || exit 1
step 90 e2e_m3 python3 experiments/bench_e2e_cuda.py --batch 1000000 --m 3 --cone exact --repeats 3 --chunks 65536,131072,262144
step 150 e2e_m3_1e7 python3 experiments/bench_e2e_cuda.py --batch 10000000 --m 3 --cone exact --repeats 2 --chunks 131072,262144,524288
step 150 bench_m3 python3 experiments/bench_quality.py --backends cuda --ms 3 --max-batch 10000000
ls -la "$OUT"
