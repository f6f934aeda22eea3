#!/usr/bin/env bash
# The GPU runs behind benchmarks.md's MJX and agent tables, one lent-GPU call each:
#
#   bash benchmarks/gpu_session.sh sim      # issue 4: 1e6-step stability, 16,384 / 1,024 / 256 envs
#                                           # (STAB_S: counting budget, STAB_T: its timeout,
#                                           # STAB_B / STAB_C: envs / steps per chunk,
#                                           # NO16K=1: no 16,384-env row, WARM=N: a
#                                           # WARM_B-env row timed after N untimed steps,
#                                           # MJX_IT="I L": MJX solver / line-search caps,
#                                           # MJX_SOLVER=Newton: MJX's solver, see
#                                           # benchmarks/solver_iterations.py,
#                                           # STAB_SEED: the random policy's seed,
#                                           # MJX_LS=while|scan: SimConfig.mjx_line_search,
#                                           # STAB_LOAD / STAB_SAVE: go on from / save the
#                                           # batch's state and totals, mjx_stability.py's
#                                           # --load-state / --save-state,
#                                           # STAB_IMPL=warp: the count on MJX's Warp
#                                           # implementation, needs warp-lang,
#                                           # STAB_ERRORS=FILE: the erroring envs' states
#                                           # for benchmarks/mjx_replay.py, --save-errors)
#   AGENT=sac bash benchmarks/gpu_session.sh agents   # issue 6: one of sac|td3|cem-mpc, trained
#                                                     # on MJX (learned ones) and evaluated
#                                                     # (WALL, NUM_ENVS, EVAL_L, ...: below)
#
# EXPERT=N also runs the scripted expert on the issue-6 evaluation episodes on N of the host's
# CPU cores (JAX off the GPU) beside the GPU work, into $OUT/res; EXPERT_ARGS adds run options
# (e.g. "--cases 8 --set sim_insertion_kv=6e4"). Not with `sim`: XLA compiles GPU programs on
# the host's CPU, and with 13 expert workers beside it the stability chunk took 305 s to
# compile (session 6).
#
# Output goes to $OUT (default ./gpu_out): gpu.log plus the results JSON files. Each command has
# its own timeout and prints rows as they finish, so a call cut off at its limit still reports.
# Needs the project importable (pip install ., or, on the lent device, `source
# benchmarks/device_wheels.sh --install` with .whl carried in). `python3 -P` keeps the source
# checkout (whose tasks/ and agents/ are mapped into the package only when installed) off
# sys.path.
# XLA_DIR=DIR puts JAX's persistent compilation cache in DIR (XLA_TAR=FILE unpacks a carried
# tarball into it first, as ignored folders do not survive between calls, even on a warm
# machine, session 19; in session 21 the stability chunk then loaded in 18 s instead of
# compiling in 143 s); XLA_BACK=1 packs the cache into $OUT/xla.tar.gz at the end (one file, as $OUT
# gives back at most 8). In session 18 the compile was 275 s of a 300 s SAC training budget;
# a cache hit needs the same card model, versions and programs (session 15: 161 s -> 13 s on
# one machine).
set -u
OUT=${OUT:-gpu_out}
[ -n "${XLA_DIR:-}" ] && export JAX_COMPILATION_CACHE_DIR=$XLA_DIR
[ -n "${XLA_TAR:-}" ] && mkdir -p "$XLA_DIR" && tar -xzf "$XLA_TAR" -C "$XLA_DIR"
mkdir -p "$OUT"
L=$OUT/gpu.log
T0=$(date +%s)
step() { local t=$1; shift; echo "=== [$(( $(date +%s) - T0 ))s] timeout $t: $*" | tee -a "$L"; timeout "$t" "$@" 2>&1 | grep --line-buffered -v "import warp\|import mujoco_warp" | tee -a "$L"; }
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee -a "$L"
PY="python3 -P"
# SIM_SET="key=value ..." passes each as --set to the expert, cpu_stability and mjx_stability
# runs below (e.g. SIM_SET=sim_wall_velocity=both: a candidate default against the current).
SETALL=()
for kv in ${SIM_SET:-}; do SETALL+=(--set "$kv"); done
EVAL="--dataset synthetic --split test --targets 3 --trials 2"
if [ -n "${EXPERT:-}" ]; then
  (JAX_PLATFORMS=cpu timeout ${EXPERT_S:-560} $PY -m coronarybench.cli run --agent expert $EVAL \
     --workers "$EXPERT" --out "$OUT/res" --quiet "${SETALL[@]}" ${EXPERT_ARGS:-} > "$OUT/expert.log" 2>&1;
   echo "expert rc=$? [$(( $(date +%s) - T0 ))s]" >> "$OUT/expert.log") &
fi
# CPUSTAB=N runs benchmarks/cpu_stability.py (the random policy's sim errors on CPU MuJoCo, to
# set beside mjx_stability.py's) on N host cores for CPUSTAB_S s, into $OUT/cpu_stability.*.
# Start such side jobs here, not with `&` in the device command: `source ... --install && (job)
# & bash gpu_session.sh` puts the install in the background list, and the GPU part then finds
# no coronarybench (session 21 lost a call that way).
if [ -n "${CPUSTAB:-}" ]; then
  (JAX_PLATFORMS=cpu timeout $(( ${CPUSTAB_S:-420} + 110 )) $PY benchmarks/cpu_stability.py \
     --workers "$CPUSTAB" --max-wall ${CPUSTAB_S:-420} --json "$OUT/cpu_stability.json" "${SETALL[@]}" \
     > "$OUT/cpu_stability.log" 2>&1; echo "cpu_stability rc=$?" >> "$OUT/cpu_stability.log") &
fi
# CONTAIN=N runs issue 3's 10,000-step containment count (benchmarks/sim_cpu.py, synthetic
# test/0-9, 1,000 random control steps each in two 500-step episodes; session 16) on N host
# cores, into $OUT/containment.log; CONTAIN_ARGS adds options (SimConfig names, e.g. "--set
# wall_velocity=both").
if [ -n "${CONTAIN:-}" ]; then
  CASES=$(printf 'synthetic:test/%s,' 0 1 2 3 4 5 6 7 8 9)
  (JAX_PLATFORMS=cpu timeout ${CONTAIN_S:-560} $PY benchmarks/sim_cpu.py --steps 1000 \
     --episode 500 --keep-going --cases "${CASES%,}" --workers "$CONTAIN" ${CONTAIN_ARGS:-} \
     > "$OUT/containment.log" 2>&1; echo "containment rc=$?" >> "$OUT/containment.log") &
fi
# EVAL_CKPT=AGENT:FILE[,AGENT:FILE] evaluates trained policies (an earlier call's
# policy.msgpack, carried in) on EVAL_WORKERS of the host's CPU cores each (CPU MuJoCo, JAX
# off the GPU) on the EVAL_L episodes, beside the GPU work, into $OUT/res (EVAL_ARGS: e.g.
# --resume with a carried journal).
EVAL_L=${EVAL_L:---dataset synthetic --split test --targets 1 --trials 1}
if [ -n "${EVAL_CKPT:-}" ]; then
  for pair in ${EVAL_CKPT//,/ }; do
    (JAX_PLATFORMS=cpu timeout ${EVAL_S:-560} $PY -m coronarybench.cli run --agent "${pair%%:*}" \
       --checkpoint "${pair#*:}" $EVAL_L --workers "${EVAL_WORKERS:-8}" --out "$OUT/res" --quiet \
       ${EVAL_ARGS:-} > "$OUT/eval_${pair%%:*}.log" 2>&1;
     echo "eval ${pair%%:*} rc=$? [$(( $(date +%s) - T0 ))s]" >> "$OUT/eval_${pair%%:*}.log") &
  done
fi
case "${1:-}" in
sim)
  IT=(); SETS=("${SETALL[@]}")
  if [ -n "${MJX_IT:-}" ]; then
    read -r it ls <<< "$MJX_IT"
    IT=(--iterations "$it" --ls-iterations "$ls")
    SETS=(--set "sim_mjx_iterations=$it" --set "sim_mjx_ls_iterations=$ls")
  fi
  [ -n "${MJX_LS:-}" ] && SETS+=(--set "sim_mjx_line_search=$MJX_LS")
  if [ -n "${MJX_SOLVER:-}" ]; then
    IT+=(--solver "$MJX_SOLVER")
    SETS+=(--set "sim_mjx_solver=$MJX_SOLVER")
  fi
  TP="$PY benchmarks/sim_throughput.py --steps 10 --schedule control --no-cpu ${IT[*]}"
  # deeper in an episode a step costs more than right after reset (session 7: two 10-step
  # chunks over the 100 cases at 4,096 envs took > 300 s): WARM untimed steps first
  [ -n "${WARM:-}" ] && step 240 $PY benchmarks/sim_throughput.py --steps 5 --schedule control \
    --no-cpu --batch ${WARM_B:-1024} --warmup "$WARM" "${IT[@]}" --json "$OUT/throughput_warm.json"
  # the 100 training cases; stops counting after STAB_S s of chunks (the table says how many
  # ran); STAB_B envs, STAB_C control steps per chunk
  step ${STAB_T:-440} $PY benchmarks/mjx_stability.py --batch ${STAB_B:-4096} \
    --chunk ${STAB_C:-10} --schedule control --total 1e6 --max-wall ${STAB_S:-240} --seed ${STAB_SEED:-0} \
    "${SETS[@]}" ${STAB_LOAD:+--load-state "$STAB_LOAD"} ${STAB_SAVE:+--save-state "$STAB_SAVE"} \
    ${STAB_IMPL:+--impl "$STAB_IMPL"} ${STAB_ERRORS:+--save-errors "$STAB_ERRORS"} \
    --json "$OUT/stability.json"
  [ -z "${NO16K:-}" ] && step 110 $TP --batch 16384
  [ -n "${ROWS:-}" ] && { step 60 $TP --batch 1024; step 60 $TP --batch 256; }
  ;;
agents)
  # One process on the card at a time: sharing it (session 5) left neither training run a log
  # row within 545 s. AGENT picks one agent per lent-GPU call (default sac).
  # Learned agents train on MJX (--train-only) for WALL s (compile included) with NUM_ENVS
  # envs, CHUNK steps and UPD updates per iteration, and no evaluation inside the loop (it
  # would compile one more MJX program, minutes on the card): the policy comes back as
  # $OUT/AGENT_train/policy.msgpack, for EVAL_CKPT in a later call. CEM-MPC plans on the MJX
  # state: CEM_ARGS episodes in one MJX batch.
  # RUN_DIR=DIR trains there instead of $OUT/AGENT_train and copies the policy, log and config
  # to $OUT/AGENT_train (the checkpoint stays: 323 MB with the replay buffer, over what $OUT
  # gives back). RESUME=1 continues from DIR's checkpoint, which only a carried DIR holds:
  # ignored folders do not survive between lent-GPU calls (session 19).
  a=${AGENT:-sac}
  if [ "$a" = cem-mpc ]; then
    # the EVAL_L episodes in one batch; the planner executes its best candidate's whole
    # horizon (one traced env.step in the program, one batched step per control step);
    # stops after CEM_WALL s (compile included), the finished episodes in $OUT/res's journal
    step ${TIMEOUT:-540} $PY -m coronarybench.cli run --agent cem-mpc $EVAL_L --backend mjx \
      --max-wall ${CEM_WALL:-480} ${CEM_ARGS:---batch 20 --agent-set horizon=4 \
      --agent-set samples=16 --agent-set elites=4 --agent-set iterations=1 \
      --agent-set execute=best --agent-set replan_every=4} --out "$OUT/res"
  else
    # EVAL_AFTER=1: the same run then evaluates the policy on EVAL_WORKERS CPU cores
    THEN=(--train-only)
    [ -n "${EVAL_AFTER:-}" ] && THEN=($EVAL_L --workers "${EVAL_WORKERS:-16}")
    [ -n "${RESUME:-}" ] && THEN+=(--resume)
    RD=${RUN_DIR:-$OUT/${a}_train}
    step ${TIMEOUT:-560} $PY -m coronarybench.cli run --agent "$a" "${THEN[@]}" \
      --train-steps 100000000 --num-envs ${NUM_ENVS:-256} \
      --train-set max_wall_s=${WALL:-300} --train-set chunk_steps=${CHUNK:-2} \
      --train-set updates_per_chunk=${UPD:-256} --train-set warmup_steps=${WARMUP:-2048} \
      --train-set replay_capacity=${REPLAY:-200000} --train-set eval_episodes=0 \
      --train-set log_every=${LOG_EVERY:-2048} --log-dir "$RD" --out "$OUT/res"
    if [ "$RD" != "$OUT/${a}_train" ]; then
      mkdir -p "$OUT/${a}_train"
      cp "$RD"/policy.* "$RD"/log.csv "$RD"/config.json "$OUT/${a}_train/" 2>/dev/null
      ls -l "$RD" | tee -a "$L"
    fi
  fi
  ;;
eval) ;;  # only the EVAL_CKPT / EXPERT jobs beside (their own timeouts)
*) echo "usage: $0 sim|agents|eval" >&2; exit 2 ;;
esac
wait
if [ -n "${XLA_BACK:-}" ]; then
  XC=$($PY -c "from coronarybench.sim.mjx_xla import compilation_cache_dir as d; print(d() or '')")
  [ -n "$XC" ] && du -sh "$XC" | tee -a "$L" && tar -czf "$OUT/xla.tar.gz" -C "$XC" . \
    && ls -l "$OUT/xla.tar.gz" | tee -a "$L"
fi
echo "=== done [$(( $(date +%s) - T0 ))s]" | tee -a "$L"
