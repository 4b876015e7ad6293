# A short device call: the fused CUDA kernel's launch settings around the best one found so far, for
# m = 3 and m = 4 exact cones (run: `bash experiments/gpu_tune_call.sh`, carry .whl).  About 2 minutes.
source experiments/gpu_setup.sh || exit 1
timeout 100 python3 experiments/tune_cuda.py --batch 500000 --repeats 2 \
  --configs "128,4;128,4,persistent;128,6;128,8;256,2;64,8" 2>&1 | tee "$OUT/tune_cuda_m3.txt"
timeout 40 python3 experiments/tune_cuda.py --batch 200000 --repeats 2 --m 4 \
  --configs "128,1;128,4" 2>&1 | tee "$OUT/tune_cuda_m4.txt"
