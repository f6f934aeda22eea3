#!/usr/bin/env bash
# The GPU runs behind benchmarks.md's MJX and agent tables, one lent-GPU call each:
#
#   bash benchmarks/gpu_session.sh sim      # issue 4: throughput variants, 16,384 envs, 1e6-step stability
#   bash benchmarks/gpu_session.sh agents   # issue 6: SAC + TD3 trained on MJX, CEM-MPC, evaluated
#
# Output goes to $OUT (default ./gpu_out): gpu.log plus the results JSON files. Each command has
# its own timeout and prints rows as they finish, so a call cut off at its limit still reports.
# Needs the project importable (pip install ., or wheels in .whl/ installed into /tmp/site
# first, as on the lent device: see the device tool's README). `python3 -P` keeps the source
# checkout (whose tasks/ and agents/ are mapped into the package only when installed) off
# sys.path.
set -u
OUT=${OUT:-gpu_out}
mkdir -p "$OUT"
L=$OUT/gpu.log
T0=$(date +%s)
step() { local t=$1; shift; echo "=== [$(( $(date +%s) - T0 ))s] timeout $t: $*" | tee -a "$L"; timeout "$t" "$@" 2>&1 | grep -v "import warp\|import mujoco_warp" | tee -a "$L"; }
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee -a "$L"
PY="python3 -P"
case "${1:-}" in
sim)
  TP="$PY benchmarks/sim_throughput.py --steps 10 --schedule control --no-cpu"
  ST="$PY benchmarks/mjx_stability.py --batch 4096 --chunk 5 --schedule control"
  step 120 $PY benchmarks/sim_throughput.py --steps 10 --schedule control --batch 4096 --cpu-steps 20
  step 150 $TP --batch 16384
  step 100 $TP --batch 1024
  step 100 $TP --batch 256
  step 560 $ST --total 1e6                  # the 100 training cases
  ;;
agents)
  export XLA_PYTHON_CLIENT_MEM_FRACTION=0.3   # three processes share the GPU
  EVAL="--dataset synthetic --split test --targets 3 --trials 2 --backend mjx"
  for a in sac td3; do
    ($PY -m coronarybench.cli run --agent $a $EVAL --batch 120 --train-steps 100000000 \
       --num-envs 1024 --train-set max_wall_s=${WALL:-270} --train-set updates_per_chunk=128 \
       --train-set eval_every=0 --train-set eval_episodes=32 --train-set eval_max_steps=100 \
       --train-set log_every=100000 --log-dir "$OUT/${a}_train" --out "$OUT/res" \
       > "$OUT/$a.log" 2>&1; echo "$a rc=$? [$(( $(date +%s) - T0 ))s]" >> "$OUT/$a.log") &
  done
  ($PY -m coronarybench.cli run --agent cem-mpc $EVAL --cases 2 --batch 12 --agent-set horizon=3 \
     --agent-set samples=16 --agent-set elites=4 --agent-set iterations=1 --out "$OUT/res" \
     > "$OUT/cem.log" 2>&1; echo "cem rc=$? [$(( $(date +%s) - T0 ))s]" >> "$OUT/cem.log") &
  wait
  ;;
*) echo "usage: $0 sim|agents" >&2; exit 2 ;;
esac
echo "=== done [$(( $(date +%s) - T0 ))s]" | tee -a "$L"
