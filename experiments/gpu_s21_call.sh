# Twenty-first session: the certified-bracket change (finish, facet certificates, the float64 redo of
# broken polytopes) on the GPU: the native tests, both backends' verdicts against the C++ build, and
# bench_quality's exact-cone m = 3 rows up to 10^7 for this code and 7653fba (carried in .old), alternately.
# Run: `bash experiments/gpu_s21_call.sh`, carry .whl and .old.
STEP_TAIL=6
source experiments/gpu_setup.sh || exit 1
step 240 tests python3 -m pytest -q -p no:cacheprovider tests/test_grasp_native.py
step 120 check python3 experiments/check_backends.py --batch 20000 --platforms cuda+cuda,cpu+c
bench=(python3 experiments/bench_quality.py --backends cuda --ms 3 --cones exact --max-batch 10000000 --repeats 3)
step 90 new_1 "${bench[@]}"
PYTHONPATH=/tmp/site:$PWD/.old step 90 old_1 "${bench[@]}"
step 90 new_2 "${bench[@]}"
PYTHONPATH=/tmp/site:$PWD/.old step 90 old_2 "${bench[@]}"
