#!/usr/bin/env bash
# jaxflight on a GPU: step throughput against N (float32, Euler and RK4, N up to 1.6e7), compile
# time, memory, and the reverse-mode gradient through 1000 steps; under 5 minutes. Needs only this
# repository and the machine's JAX (nothing is installed). Results: benchmarks/results/gpu-*.json.
#
#   bash benchmarks/gpu.sh                            # on the GPU machine
#   JAX_PLATFORMS=cpu bash benchmarks/gpu.sh --smoke  # check the code path anywhere (tiny sizes, no gradient)
set -euo pipefail
cd "$(dirname "$0")/.."
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
# Let JAX's GPU allocator grow instead of taking 75 % of the memory up front (peak memory reads better).
export XLA_PYTHON_CLIENT_PREALLOCATE="${XLA_PYTHON_CLIENT_PREALLOCATE:-false}"
PY="${PYTHON:-python3}"
"$PY" -c "import jax; print('jax', jax.__version__, jax.devices())"
exec timeout 295 "$PY" -m benchmarks gpu "$@"
