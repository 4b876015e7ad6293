# A short device call: the warp and thread drivers of the fused CUDA kernel compiled without
# multiply-add contraction (PATCHTREE_NVRTC_FLAGS=--fmad=false), where they must give the same bits
# (tune_cuda's "same" column); and the warp driver against the host build (run: `bash
# experiments/gpu_fmad_call.sh`, carry .whl).  About 2 minutes.
source experiments/gpu_setup.sh || exit 1
export PATCHTREE_NVRTC_FLAGS=--fmad=false
step 60 fmad_off_m3 python3 experiments/tune_cuda.py --batch 200000 --repeats 1 --configs "128,4;128,4,warp;64,8,warp"
step 50 fmad_off_check env PATCHTREE_CUDA_LAUNCH=128,4,warp python3 experiments/check_backends.py --batch 20000 --platforms cuda+cuda,cpu+c
step 50 fmad_off_m4_k8 python3 experiments/tune_cuda.py --batch 100000 --repeats 1 --m 4 --cone 8 --configs "128,4;128,4,warp"
step 50 fmad_off_m5 python3 experiments/tune_cuda.py --batch 100000 --repeats 1 --m 5 --configs "128,4;128,4,warp"
