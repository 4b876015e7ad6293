# Twenty-third session: the fused kernels' history certificate (finish's b_hist; capacity-stopped
# grasps left to the overflow redo instead of the float64 redo) on the GPU: the CUDA build's verdicts
# and values against the C++ build (the warp driver's warp_max compiled by NVRTC), and bench_quality's
# exact-cone m = 3 rows up to 10^7 and m = 5 rows up to 10^6 for this code and the last landed one
# (825cbd8, carried in .old), alternately.  (The native tests run CUDA's host glue on a fake CuPy, so
# they are left to the CPU: check_backends is the real kernel's test here.)
# Run: `bash experiments/gpu_s23_call.sh`, carry .whl and .old.  (The session itself got only an H200's
# last minutes: it ran the two m = 3 rounds, without the check and the m = 5 rows.)
STEP_TAIL=6
source experiments/gpu_setup.sh || exit 1
step 110 check python3 experiments/check_backends.py --batch 20000 --platforms cuda+cuda,cpu+c
bench=(python3 experiments/bench_quality.py --backends cuda --ms 3 --cones exact --max-batch 10000000 --repeats 3)
ab 85 m3_1 "${bench[@]}"
ab 85 m3_2 "${bench[@]}"
ab 60 m5 python3 experiments/bench_quality.py --backends cuda --ms 5 --cones exact --max-batch 1000000 --repeats 3
