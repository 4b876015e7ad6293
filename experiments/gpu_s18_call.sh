# Eighteenth session: the first GPU measurement of the precision guard as fixed in the seventeenth
# (ab19010; inputs gathered during the CUDA launches), with the eighteenth's kernel changes (the
# rank-deficient seed's bound, short normals, the 2e-4 float32 floor limit).  bench_quality's
# exact-cone m = 3 rows up to 10^7 grasps: this code, then the fifteenth session's start (70aa26a,
# before the guard; carried in .old), then the fused kernel's tests on the card, then this code again.
# Run: `bash experiments/gpu_s18_call.sh`, carry .whl and .old (a short call: device time was scarce).
STEP_TAIL=9
source experiments/gpu_setup.sh || exit 1
bench=(python3 experiments/bench_quality.py --backends cuda --ms 3 --cones exact --max-batch 10000000 --repeats 3)
step 100 new_1 "${bench[@]}"
PYTHONPATH=/tmp/site:$PWD/.old step 100 old_1 "${bench[@]}"
STEP_TAIL=6 step 150 pytest_cuda python3 -m pytest -q -rfEs -p no:cacheprovider tests/test_grasp_native.py
step 100 new_2 "${bench[@]}"
