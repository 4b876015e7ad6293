# Tenth session: the default test suite on the GPU (run: `bash experiments/gpu_s10_tests.sh`, carry
# .whl). JAX's default backend there is the GPU, so every kernel, planner, IK and MJX test runs on it;
# the fused C++ and CUDA kernels' tests run too. ../shared/meshes is not on the device: those tests skip.
source experiments/gpu_setup.sh || exit 1
python3 -c "import jax; print(jax.default_backend(), jax.devices())" | tee "$OUT/backend.txt"
STEP_TAIL=40 step 560 pytest python3 -m pytest -q -rfEs -p no:cacheprovider tests
