# Seventeenth session: the precision guard's inputs are now gathered during the CUDA launches (no host
# pass over the batch).  bench_quality's exact-cone m = 3 rows up to 10^7 grasps, this code and the
# fifteenth session's start (70aa26a, before the guard; carried in .old), alternately on one warm card.
# Run: `bash experiments/gpu_s17_call.sh`, carry .whl and .old.  The CUDA tests: gpu_s17_tests.sh.
STEP_TAIL=9
source experiments/gpu_setup.sh || exit 1
# (a command, not a shell function: `timeout` in step runs programs only)
bench=(python3 experiments/bench_quality.py --backends cuda --ms 3 --cones exact --max-batch 10000000 --repeats 3)
for i in 1 2; do
  step 140 new_$i "${bench[@]}"
  PYTHONPATH=/tmp/site:$PWD/.old step 140 old_$i "${bench[@]}"
done
