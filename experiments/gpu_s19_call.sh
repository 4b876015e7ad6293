# Nineteenth session: the first GPU run of the code since the precision guard's fix (ab19010) and the
# eighteenth session's kernel changes.  bench_quality's exact-cone m = 3 rows up to 10^7 grasps, this
# code and the fifteenth session's start (70aa26a, before the guard; carried in .old), alternately on
# one warm card, with the fused kernel's tests on the card between them.  A shorter gpu_s17_call.sh
# (one old run, not two), to fit the device time left after failed starts.
# Run: `bash experiments/gpu_s19_call.sh`, carry .whl and .old.
STEP_TAIL=9
source experiments/gpu_setup.sh || exit 1
bench=(python3 experiments/bench_quality.py --backends cuda --ms 3 --cones exact --max-batch 10000000 --repeats 3)
step 90 new_1 "${bench[@]}"
PYTHONPATH=/tmp/site:$PWD/.old step 90 old_1 "${bench[@]}"
STEP_TAIL=6 step 140 pytest_cuda python3 -m pytest -q -rfEs -p no:cacheprovider tests/test_grasp_native.py
step 90 new_2 "${bench[@]}"
