# Eighth session, fifth call (run: `bash experiments/gpu_s8e_call.sh`, carry .whl): mu and rho cast a
# launch at a time (not the whole batch before the first launch): bench_e2e_cuda at 10^7 grasps and the
# m = 3 exact-cone benchmark to 10^7.
STEP_TAIL=14
source experiments/gpu_setup.sh || exit 1
step 150 e2e_m3_1e7 python3 experiments/bench_e2e_cuda.py --batch 10000000 --m 3 --cone exact --repeats 2 --chunks 262144,524288
step 150 bench_m3 python3 experiments/bench_quality.py --backends cuda --ms 3 --cones exact --max-batch 10000000
ls -la "$OUT"
