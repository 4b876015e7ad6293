# Nineteenth session, the least call that answers the question: this code against 70aa26a (carried
# in .old), bench_quality's exact-cone m = 3 rows up to 10^7 grasps, one run each on one warm card, then
# this code again.  For the device time left after failed starts (gpu_s17_call.sh is the full call).
# Run: `bash experiments/gpu_s19_min.sh`, carry .whl and .old.
STEP_TAIL=9
source experiments/gpu_setup.sh || exit 1
bench=(python3 experiments/bench_quality.py --backends cuda --ms 3 --cones exact --max-batch 10000000 --repeats 3)
step 90 new_1 "${bench[@]}"
PYTHONPATH=/tmp/site:$PWD/.old step 90 old_1 "${bench[@]}"
step 90 new_2 "${bench[@]}"
