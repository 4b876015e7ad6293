# Seventeenth session: the fused-kernel and quality tests on the GPU (CuPy and a card: the CUDA tests
# run, not skip).  Run: `bash experiments/gpu_s17_tests.sh`, carry .whl.
STEP_TAIL=14
source experiments/gpu_setup.sh || exit 1
step 400 pytest_cuda python3 -m pytest -q -rfEs -p no:cacheprovider tests/test_grasp_native.py tests/test_grasp_quality.py
