# Twenty-fourth session: the twenty-third session's history certificate (e969c08, e82c837) and the
# page-locked copies (b6e7ed1) on a real GPU, in what each call could hold.  Carry .whl and .old
# (.old = `git archive 825cbd8 patchtree_jax`).
# `bash experiments/gpu_s24_call.sh check` (ran on an H200, before the page-locked copies): the CUDA
#   build's verdicts and values against the C++ build, one A/B round of bench_quality's exact-cone m = 3
#   rows up to 10^7 against 825cbd8, and this code's m = 5 rows.
# `bash experiments/gpu_s24_call.sh staged-min` (ran on an H100, the last device minutes, most needed
#   first): the check (its 50 s ran out while the fresh card compiled), this code's m = 3 rows, and
#   bench_e2e_cuda at 10^7.
# `bash experiments/gpu_s24_call.sh rounds` (ran warm on the same H100 after it): more m = 3 rows of
#   this code, with one of 825cbd8 between them, then the check again.
STEP_TAIL=6
source experiments/gpu_setup.sh || exit 1
bench=(python3 experiments/bench_quality.py --backends cuda --ms 3 --cones exact --max-batch 10000000 --repeats 3)
check=(python3 experiments/check_backends.py --batch 20000 --platforms cuda+cuda,cpu+c)
if [ "$1" = check ]; then
  step 110 check "${check[@]}"
  ab 85 m3_1 "${bench[@]}"
  step 60 m5_new python3 experiments/bench_quality.py --backends cuda --ms 5 --cones exact --max-batch 1000000 --repeats 3
elif [ "$1" = staged-min ]; then
  step 50 check "${check[@]}"
  step 80 m3_new "${bench[@]}"
  STEP_TAIL=14 step 75 e2e python3 experiments/bench_e2e_cuda.py --batch 10000000
elif [ "$1" = rounds ]; then
  step 90 m3_new2 "${bench[@]}"
  ab 40 r3 "${bench[@]}"
  step 40 r4_new "${bench[@]}"
  step 70 check "${check[@]}"
else
  echo "usage: bash experiments/gpu_s24_call.sh check|staged-min|rounds" >&2
  exit 2
fi
