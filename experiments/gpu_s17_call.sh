# Seventeenth session: the precision guard's inputs are now gathered during the CUDA launches (no host
# pass over the batch).  bench_quality's exact-cone m = 3 rows up to 10^7 grasps, this code and the
# fifteenth session's start (70aa26a, before the guard; carried in .old), alternately on one warm card,
# with the fused kernel's tests (CUDA glue, the guard's inputs) on the card between the two pairs.
# Run: `bash experiments/gpu_s17_call.sh`, carry .whl and .old.
STEP_TAIL=9
source experiments/gpu_setup.sh || exit 1
# (a command, not a shell function: `timeout` in step runs programs only)
bench=(python3 experiments/bench_quality.py --backends cuda --ms 3 --cones exact --max-batch 10000000 --repeats 3)
step 100 new_1 "${bench[@]}"
PYTHONPATH=/tmp/site:$PWD/.old step 100 old_1 "${bench[@]}"
STEP_TAIL=6 step 150 pytest_cuda python3 -m pytest -q -rfEs -p no:cacheprovider tests/test_grasp_native.py
step 100 new_2 "${bench[@]}"
PYTHONPATH=/tmp/site:$PWD/.old step 100 old_2 "${bench[@]}"
