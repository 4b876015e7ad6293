# Twenty-fourth session: the twenty-third session's history certificate (e969c08, e82c837) on a real
# GPU, with what one call can hold.  `bash experiments/gpu_s24_call.sh check` (whatever card comes):
# the CUDA build's verdicts and values against the C++ build, one A/B round of bench_quality's
# exact-cone m = 3 rows up to 10^7 against 825cbd8 (carried in .old), and this code's m = 5 rows.
# `bash experiments/gpu_s24_call.sh rate` (for an H100): two A/B rounds of the m = 3 rows.
# `bash experiments/gpu_s24_call.sh staged`: the launches' copies through page-locked buffers (after the
# check call found 9.0e6 grasps/s from host arrays against 1.08e7 from GPU arrays on an H200): the check,
# bench_e2e_cuda at 10^7, and one A/B round of the m = 3 rows against 825cbd8.
# Carry .whl and .old (.old = `git archive 825cbd8 patchtree_jax`).
STEP_TAIL=6
source experiments/gpu_setup.sh || exit 1
bench=(python3 experiments/bench_quality.py --backends cuda --ms 3 --cones exact --max-batch 10000000 --repeats 3)
if [ "$1" = check ]; then
  step 110 check python3 experiments/check_backends.py --batch 20000 --platforms cuda+cuda,cpu+c
  ab 85 m3_1 "${bench[@]}"
  step 60 m5_new python3 experiments/bench_quality.py --backends cuda --ms 5 --cones exact --max-batch 1000000 --repeats 3
elif [ "$1" = staged-min ]; then  # what the last device minutes held, most needed first
  step 50 check python3 experiments/check_backends.py --batch 20000 --platforms cuda+cuda,cpu+c
  step 80 m3_new "${bench[@]}"
  STEP_TAIL=14 step 75 e2e python3 experiments/bench_e2e_cuda.py --batch 10000000
elif [ "$1" = staged ]; then
  step 110 check python3 experiments/check_backends.py --batch 20000 --platforms cuda+cuda,cpu+c
  STEP_TAIL=14 step 120 e2e python3 experiments/bench_e2e_cuda.py --batch 10000000
  ab 85 m3_1 "${bench[@]}"
else
  ab 85 m3_1 "${bench[@]}"
  ab 85 m3_2 "${bench[@]}"
fi
