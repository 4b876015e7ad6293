# Fifteenth session: the kernels' tolerances now follow the largest wrench norm over the disks
# (setup_grasp, shared by the CUDA drivers).  On the GPU: the fused-kernel and quality tests, then
# bench_quality's exact-cone m = 3 rows of this code and of the session's start (70aa26a, carried in
# .old), alternately.  Run: `bash experiments/gpu_s15_call.sh`, carry .whl and .old.
STEP_TAIL=14
source experiments/gpu_setup.sh || exit 1
step 300 pytest_cuda python3 -m pytest -q -rfEs -p no:cacheprovider tests/test_grasp_native.py tests/test_grasp_quality.py
# (a command, not a shell function: `timeout` in step runs programs only)
bench=(python3 experiments/bench_quality.py --backends cuda --ms 3 --cones exact --max-batch 1000000 --repeats 3)
for i in 1 2; do
  step 90 new_$i "${bench[@]}"
  PYTHONPATH=/tmp/site:$PWD/.old step 90 old_$i "${bench[@]}"
done
