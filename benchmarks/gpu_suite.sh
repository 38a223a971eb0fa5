#!/usr/bin/env bash
# Every GPU check and benchmark of the project in one go, on cuda:0, each table saved in DIR.
#
#   bash benchmarks/gpu_suite.sh DIR [CPU_REFERENCE.npz]
#
# Run from the repository root with the package importable (installed; or installed with
# `pip install --no-deps --no-build-isolation --no-index --target DIR .` and DIR on PYTHONPATH) and
# MuJoCo Warp for the throughput comparison. CPU_REFERENCE.npz: CPU rollouts recorded elsewhere
# with `python benchmarks/gpu_check.py --save-reference FILE` (for a Warp without its CPU backend).
# Each step has a time limit (seconds, env vars T_*), so one slow step cannot eat the rest.
# ONLY="name name ..." runs just those steps (the names are the tables' file names, e.g.
# ONLY="gpu_check pytest_cuda"); PYTHON overrides the interpreter (default python3).
set -u
out=${1:?usage: gpu_suite.sh DIR [CPU_REFERENCE.npz]}
ref=${2:-}
mkdir -p "$out"
py=${PYTHON:-python3}
only=" ${ONLY:-} "
run() {  # run NAME SECONDS CMD...: the command's output, without Warp's module-load lines, to DIR/NAME.txt
  local name=$1 limit=$2; shift 2
  if [ -n "${ONLY:-}" ] && [[ "$only" != *" $name "* ]]; then return 0; fi
  echo "== $name (limit ${limit} s)"
  ( timeout "$limit" "$@" 2>&1 | grep --line-buffered -v "^Module " ) | tee "$out/$name.txt" | tail -40
}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
for name in ${ONLY:-}; do
  grep -q "^run $name " "$0" || { echo "ONLY: unknown step '$name' (the step names are the run lines' first words in $0)" >&2; exit 2; }
done
run gpu_check "${T_CHECK:-180}" $py benchmarks/gpu_check.py --quick ${ref:+--reference "$ref"}
run pytest_cuda "${T_TESTS:-300}" $py -m pytest -q -rs -p no:cacheprovider -m cuda tests/test_sim_cuda.py \
  tests/test_sim_grad_cuda.py tests/test_imitation_env.py tests/test_imitation_eval.py tests/test_imitation_graph_step.py \
  tests/test_projection_graph.py tests/test_diffusion_speed.py tests/test_imitation_obs_kernel.py tests/test_projection_host.py
run env_graph_check "${T_GRAPH:-120}" $py benchmarks/env_graph_check.py
run projection_graph_check "${T_PROJ:-180}" $py benchmarks/projection_graph_check.py
run projection_graph_check_obs_kernel "${T_PROJ:-180}" $py benchmarks/projection_graph_check.py --observation-kernel
run projection_host_time "${T_HOST:-300}" $py benchmarks/projection_host_time.py --device cuda
run observation_time "${T_OBS:-120}" $py benchmarks/observation_time.py --device cuda:0 --batch 1 1024 8192 --frames 1 2
run sim_throughput "${T_SIM:-300}" $py benchmarks/sim_throughput.py --cuda-only --quick --engines ours mujoco_warp
run physdiff_speed "${T_SPEED:-300}" $py benchmarks/physdiff_speed.py --device cuda --batches 1,16,256 --steps 50,1000
run physdiff_speed_196 "${T_SPEED196:-120}" $py benchmarks/physdiff_speed.py --device cuda --batches 1 --steps 50 --seconds 9.8
run physdiff_speed_eager "${T_SPEED:-300}" $py benchmarks/physdiff_speed.py --device cuda --batches 1,16,256 --steps 50,1000 --eager-projection --torch-observation
run physdiff_speed_196_eager "${T_SPEED196:-120}" $py benchmarks/physdiff_speed.py --device cuda --batches 1 --steps 50 --seconds 9.8 --eager-projection --torch-observation
run physdiff_speed_196_torch_obs "${T_SPEED196:-120}" $py benchmarks/physdiff_speed.py --device cuda --batches 1 --steps 50 --seconds 9.8 --torch-observation
run diffusion_speed "${T_DIFF:-300}" $py benchmarks/diffusion_speed.py --device cuda --baseline --compile off
run diffusion_speed_compiled "${T_DIFF:-300}" $py benchmarks/diffusion_speed.py --device cuda --compile on --no-sample
echo "tables in $out"
