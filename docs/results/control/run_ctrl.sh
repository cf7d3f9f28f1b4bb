#!/usr/bin/env bash
# The control runs of issues 21 (DIDA against the delayed baselines at equal steps) and 22
# (variants of DIDA's imitation step), as launched. Each line is resumable: rerun it after a
# kill and it continues from the last finished trial / iteration. Outputs go to
# reports/ctrl/<name>/; `python -m fxdelay.control.compare collect` copies the small result
# files to docs/results/control/<name>/ and `... render` rebuilds the tables and figures.
#
# Run from a snapshot of the tree (git worktree add /work/ctrl-run <commit>) so that editing
# the working tree never changes a running job; the manifests record the commit.
set -euo pipefail
cd "$(dirname "$0")/../../.."
# THREADS=N gives one run N torch threads (default 1: two runs side by side on this 2-core box;
# a second thread speeds one SAC run up only a little, its matrices being small)
export PYTHONPATH=$PWD OMP_NUM_THREADS=${THREADS:-1} MKL_NUM_THREADS=${THREADS:-1} OMP_WAIT_POLICY=passive
PY=${PY:-/work/main/.venv/bin/python}
mkdir -p reports/ctrl/logs
what=${1:?usage: run_ctrl.sh pendulum-dida10|dida|hc-variant|hc-expert|expert|pendulum-variant|variant|trpo|pendulum-delays|pendulum-delays-asac|pendulum-delays-msac|sac}
seed_refs() {  # reuse the committed reference (expert) trials of a task: same spec, same seeds
    local src=docs/results/control/$1/trials/$2/expert dst=reports/ctrl/$3/trials/$2
    [ -d "$src" ] && mkdir -p "$dst" && cp -rn "$src" "$dst/" || true
}
runner=(--runner sequential)  # one trial at a time unless a case says otherwise
case "$what" in
pendulum-dida10)  # issue 13's 5 seeds (read back from the committed trials) + seeds 5-9
    out=pendulum-dida10
    mkdir -p reports/ctrl/$out/trials/Pendulum-v1-d5
    cp -rn docs/results/control/pendulum-dida/trials/Pendulum-v1-d5/{dida,expert} \
        reports/ctrl/$out/trials/Pendulum-v1-d5/
    args=(--envs Pendulum-v1 --methods dida --seeds 0 1 2 3 4 5 6 7 8 9 --iterations 25) ;;
hc-variant)  # LOSS=critic|gaussian|belief|rollout|mse on HalfCheetah, ITER x 10k steps, SEEDS;
    # ALGO=tqc imitates the zoo's TQC agent instead of its SAC, EXPERT_SEED=S the SAC trained
    # here by `run_ctrl.sh hc-expert` (variant (d), the expert's speed): their references
    # (undelayed, naive, random) are measured anew in that folder
    expert=(${ALGO:+--algo $ALGO} ${EXPERT_SEED:+--expert trained --expert-seed $EXPERT_SEED})
    out=hc-${LOSS:?LOSS=critic|gaussian|belief|rollout|mse}${ALGO:+-$ALGO}${EXPERT_SEED:+-trained$EXPERT_SEED}-${ITER:-20}it
    [ -n "${ALGO:-}${EXPERT_SEED:-}" ] || seed_refs halfcheetah-dida HalfCheetah-v5-d5 "$out"
    args=(--envs HalfCheetah-v5 --methods dida --seeds ${SEEDS:-0} --iterations "${ITER:-20}"
          --eval-every 5 --loss "$LOSS" ${WEIGHT:+--loss-weight $WEIGHT} "${expert[@]}") ;;
hc-expert)  # a slower HalfCheetah expert for variant (d): SB3 SAC undelayed, STEPS (60k: well
    # short of the zoo's), seed EXPERT_SEED; model.zip stays in reports/control/experts/
    git rev-parse HEAD > reports/ctrl/hc-expert.commit 2>/dev/null || true
    exec nice -n 19 "$PY" -m fxdelay control expert train --env HalfCheetah-v5 \
        --steps "${STEPS:-60000}" --seed "${EXPERT_SEED:-0}" >>reports/ctrl/logs/hc-expert.log 2>&1 ;;
expert)  # a slower expert for variant (d) on ENV (Walker2d-v5, ...): SB3 SAC undelayed, STEPS,
    # seed EXPERT_SEED; model.zip stays in reports/control/experts/ (hc-expert is this on
    # HalfCheetah, kept under its own name for the committed run)
    env=${ENV:?ENV=Walker2d-v5|...}
    short=$(echo "${env%-v*}" | tr '[:upper:]' '[:lower:]')
    git rev-parse HEAD > "reports/ctrl/$short-expert.commit" 2>/dev/null || true
    exec nice -n 19 "$PY" -m fxdelay control expert train --env "$env" \
        --steps "${STEPS:-60000}" --seed "${EXPERT_SEED:-0}" >>"reports/ctrl/logs/$short-expert.log" 2>&1 ;;
pendulum-variant)  # LOSS on Pendulum, ITER x 10k steps (the "does not lose on Pendulum" check)
    out=pendulum-${LOSS:?LOSS=critic|gaussian|belief}-${ITER:-10}it
    seed_refs pendulum-dida Pendulum-v1-d5 "$out"
    args=(--envs Pendulum-v1 --methods dida --seeds ${SEEDS:-0 1 2} --iterations "${ITER:-10}"
          --loss "$LOSS" ${WEIGHT:+--loss-weight $WEIGHT}) ;;
variant)  # LOSS on ENV (Swimmer-v5, Reacher-v5, Walker2d-v5, ...), ITER x 10k steps, SEEDS:
    # the "does not lose elsewhere" check of issue 22, beside the task's main DIDA folder.
    # REFS=fresh measures the expert references anew instead of reading the main folder's:
    # needed where the expert was retrained (Reacher: the SAC trained here is not
    # bit-reproducible, so today's DIDA is rerun with LOSS=mse beside the variant)
    # EXPERT_SEED=S imitates the slower SAC trained here by `run_ctrl.sh expert` (variant
    # (d)); its references are measured anew in that folder
    env=${ENV:?ENV=Swimmer-v5|Reacher-v5|Walker2d-v5}
    short=$(echo "${env%-v*}" | tr '[:upper:]' '[:lower:]')
    out=$short-${LOSS:?LOSS=critic|gaussian|belief|rollout|mse}${EXPERT_SEED:+-trained$EXPERT_SEED}-${ITER:-20}it
    [ "${REFS:-}" = fresh ] || [ -n "${EXPERT_SEED:-}" ] || seed_refs "$short-dida" "$env-d5" "$out"
    args=(--envs "$env" --methods dida --seeds ${SEEDS:-0 1 2} --iterations "${ITER:-20}"
          --eval-every 5 --loss "$LOSS" ${WEIGHT:+--loss-weight $WEIGHT}
          ${EXPERT_SEED:+--expert trained --expert-seed $EXPERT_SEED}) ;;
trpo)  # M-TRPO and A-TRPO (SB3-contrib defaults; RL-Zoo's on Pendulum) on ENV for STEPS
    env=${ENV:-Pendulum-v1}
    out=trpo-$env-${STEPS:-100000}
    case "$env" in
    Pendulum-v1) seed_refs pendulum-dida Pendulum-v1-d5 "$out" ;;
    HalfCheetah-v5) seed_refs halfcheetah-dida HalfCheetah-v5-d5 "$out" ;;
    Walker2d-v5) seed_refs walker2d-dida Walker2d-v5-d5 "$out" ;;
    Swimmer-v5) seed_refs swimmer-dida Swimmer-v5-d5 "$out" ;;
    Reacher-v5) seed_refs reacher-dida Reacher-v5-d5 "$out" ;;
    esac
    args=(--envs "$env" --methods ${METHODS:-m-trpo a-trpo} --seeds ${SEEDS:-0 1 2}
          --baseline-steps "${STEPS:-100000}" --baseline-eval-every "${EVAL:-10000}"
          --baseline-checkpoint-every "${EVAL:-10000}") ;;
dida)  # DIDA itself (the paper's MSE, every default) on ENV for ITER x 10k own steps, SEEDS,
    # a test every 5 iterations, the main folder's expert references: issue 21's DIDA to 1M
    # beside the TRPO 1M runs (the main <task>-dida/ folders stop at 500k)
    env=${ENV:?ENV=Swimmer-v5|Walker2d-v5|HalfCheetah-v5}
    short=$(echo "${env%-v*}" | tr '[:upper:]' '[:lower:]')
    out=$short-dida-${ITER:-100}it
    seed_refs "$short-dida" "$env-d5" "$out"
    args=(--envs "$env" --methods dida --seeds ${SEEDS:-0 1 2} --iterations "${ITER:-100}"
          --eval-every 5) ;;
pendulum-delays)  # final return vs delay: DIDA (ITER x 10k) and the TRPO baselines (STEPS).
    # The committed trials (DIDA, the expert references) are read back, so adding
    # METHODS="dida m-trpo a-trpo" runs only the baselines and the aggregate keeps DIDA
    out=pendulum-delays
    mkdir -p reports/ctrl/$out
    [ -d docs/results/control/$out/trials ] && cp -rn docs/results/control/$out/trials reports/ctrl/$out/
    args=(--envs Pendulum-v1 --delays ${DELAYS:-0 2 5 10 15} --methods ${METHODS:-dida}
          --seeds ${SEEDS:-0 1 2} --iterations "${ITER:-10}" --eval-every 5
          --baseline-steps "${STEPS:-100000}" --baseline-eval-every "${EVAL:-20000}"
          --baseline-checkpoint-every "${EVAL:-20000}") ;;
pendulum-delays-asac|pendulum-delays-msac)  # A-SAC / M-SAC in the delay sweep (A-SAC converges by
    # ~20k on Pendulum; M-SAC gets the same fixed budget), parallel trials unless RUNNER=sequential
    method=${what#pendulum-delays-}; method=${method:0:1}-sac
    out=$what
    runner=(--runner ray --num-cpus "${CPUS:-2}")  # RUNNER=sequential overrides (below)
    args=(--envs Pendulum-v1 --delays ${DELAYS:-0 2 10 15} --methods "$method" --seeds ${SEEDS:-0 1 2}
          --baseline-steps "${STEPS:-20000}" --baseline-eval-every 5000
          --baseline-checkpoint-every 5000) ;;
sac)  # METHOD=m-sac|a-sac (SB3 defaults, one thread) on ENV for STEPS, one folder per method so
    # that M-SAC and A-SAC run as two processes side by side (issue 21's 200k SAC rows)
    env=${ENV:-HalfCheetah-v5}
    method=${METHOD:?METHOD=m-sac|a-sac}
    out=${method//-/}-$env-${STEPS:-200000}
    short=$(echo "${env%-v*}" | tr '[:upper:]' '[:lower:]')
    seed_refs "$short-dida" "$env-d5" "$out"
    args=(--envs "$env" --methods "$method" --seeds ${SEEDS:-0 1 2}
          --baseline-steps "${STEPS:-200000}" --baseline-eval-every "${EVAL:-10000}"
          --baseline-checkpoint-every "${EVAL:-10000}") ;;
*) echo "unknown run $what" >&2; exit 2 ;;
esac
# RUNNER=ray|sequential overrides a case's runner: RUNNER=ray runs CPUS (default 2) trials at
# once on a local Ray instance (issue 21's TRPO and DIDA to 1M: two trials at a time)
case "${RUNNER:-}" in
ray) runner=(--runner ray --num-cpus "${CPUS:-2}") ;;
sequential) runner=(--runner sequential) ;;
esac
git rev-parse HEAD > "reports/ctrl/$out.commit" 2>/dev/null || true
exec nice -n 19 "$PY" -m fxdelay control sweep "${runner[@]}" --out "reports/ctrl/$out" \
    --eval-episodes 10 "${args[@]}" >>"reports/ctrl/logs/$out.log" 2>&1
