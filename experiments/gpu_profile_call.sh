# Seventh session, one call (run: `bash experiments/gpu_profile_call.sh`, carry .whl, which must also
# hold the sixth session's kernel: `git show 0b337f2:patchtree_jax/grasp/epa_kernel.cu >
# .whl/k_s6.cu`): the kernel against the sixth session's, same run
# (ab_cuda: m = 3 exact on the warp driver, also without contraction, where both must give the same
# bits; m = 3 k = 8 on the thread driver), the end-to-end split of
# evaluate(backend="cuda") (bench_e2e_cuda), the m = 3 benchmark to 10^7 grasps, then Nsight Compute on
# one launch of the warp driver with line info.  Clocks are left as found (--clock-control none).
# About 9 minutes.
STEP_TAIL=8
source experiments/gpu_setup.sh || exit 1
K=patchtree_jax/grasp/epa_kernel.cu
step 120 ab_m3_exact python3 experiments/ab_cuda.py --sources .whl/k_s6.cu,$K --m 3 --cone exact --launch 128,4,warp
PATCHTREE_NVRTC_FLAGS=--fmad=false step 90 ab_m3_exact_fmad_off python3 experiments/ab_cuda.py --sources .whl/k_s6.cu,$K --batch 200000 --m 3 --cone exact --launch 128,4,warp
step 90 ab_m3_k8 python3 experiments/ab_cuda.py --sources .whl/k_s6.cu,$K --m 3 --cone 8 --launch 128,4
step 200 bench_m3 python3 experiments/bench_quality.py --backends cuda --ms 3 --max-batch 10000000
step 90 e2e_m3 python3 experiments/bench_e2e_cuda.py --batch 1000000 --m 3 --cone exact --repeats 3
NCU=$(command -v ncu || ls /opt/nvidia/nsight-compute/*/ncu 2>/dev/null | head -1)
echo "ncu: $NCU"
PATCHTREE_NVRTC_FLAGS="-lineinfo" timeout 200 "$NCU" --clock-control none --kernel-name regex:epa_quality \
  --launch-count 1 --set full --import-source yes -f -o "$OUT/warp_m3" \
  python3 experiments/profile_cuda.py --batch 200000 --m 3 --cone exact --launch 128,4,warp 2>&1 | tail -4
"$NCU" --import "$OUT/warp_m3.ncu-rep" --page details > "$OUT/warp_m3_details.txt" 2>&1
"$NCU" --import "$OUT/warp_m3.ncu-rep" --page source --csv --print-source sass > "$OUT/warp_m3_sass.csv" 2>&1 \
  || "$NCU" --import "$OUT/warp_m3.ncu-rep" --page source --csv > "$OUT/warp_m3_sass.csv" 2>&1
grep -E "Duration|Registers Per|Achieved Occupancy|Theoretical Occupancy|L1/TEX Hit|L2 Hit|Memory Throughput|DRAM Through|Compute \(SM\)|Issue Slots Busy|No Eligible|Warp Cycles Per Issued|Local" "$OUT/warp_m3_details.txt" | head -30
ls -la "$OUT"
