#!/usr/bin/env bash
# The at-scale control runs of issue 13, as launched (each line resumable: rerun it after a
# kill and it continues from the last finished iteration / trial). Outputs go to
# reports/scale/<name>/; the small result files are copied to docs/results/control/.
set -euo pipefail
cd "$(dirname "$0")/../../.."
export PYTHONPATH=$PWD OMP_WAIT_POLICY=passive
PY=${PY:-/work/main/.venv/bin/python}
mkdir -p reports/scale/logs
what=${1:?usage: run_scale.sh pendulum-dida|pendulum-baselines|pendulum-report|halfcheetah-dida|walker2d-dida|swimmer-dida|reacher-expert|reacher-dida|halfcheetah-dida-1m|halfcheetah-dida-buffer50|mujoco-asac}
case "$what" in
pendulum-dida)  # 5 seeds x 25 iterations x 10,000 steps = 250k steps
    args=(--envs Pendulum-v1 --methods dida --seeds 0 1 2 3 4 --iterations 25) ;;
pendulum-baselines)  # same folder: the DIDA trials are reused, the baselines added.
    # SAC runs at ~35 steps/s on this loaded box, so 50k steps x 3 seeds is what fits
    args=(--envs Pendulum-v1 --methods dida "${METHOD:-a-sac}" --seeds ${SEEDS:-0 1 2}
          --iterations 25 --baseline-steps "${STEPS:-50000}" --baseline-eval-every 5000) ;;
pendulum-report)  # one table of what finished in pendulum-dida: DIDA (5 seeds) and both
    # baselines (3 seeds); each baselines run above rewrites the aggregate with its own method
    args=(--envs Pendulum-v1 --methods dida a-sac m-sac --seeds 0 1 2 3 4 --iterations 25
          --baseline-steps "${STEPS:-50000}" --baseline-eval-every 5000 --report-only) ;;
halfcheetah-dida|walker2d-dida|swimmer-dida|reacher-dida)  # 3 seeds x 50 it. x 10k = 500k steps
    case "$what" in
    halfcheetah-dida) env=HalfCheetah-v5 ;; walker2d-dida) env=Walker2d-v5 ;;
    swimmer-dida) env=Swimmer-v5 ;; reacher-dida) env=Reacher-v5 ;;
    esac
    # ITER=20 (200k steps) for Swimmer and Reacher: what fitted after HalfCheetah/Walker2d.
    # These ran with the paper's MSE, which is every task's default again (HalfCheetah's was
    # belief for one stop of issue 22); LOSS=belief etc. runs a variant (into a new folder)
    args=(--envs "$env" --methods dida --seeds 0 1 2 --iterations "${ITER:-50}" --eval-every 5
          ${LOSS:+--loss $LOSS}) ;;
halfcheetah-dida-1m)  # seed 0 of halfcheetah-dida extended from 500k to 1M steps
    src=reports/scale/halfcheetah-dida/trials/HalfCheetah-v5-d5
    dst=reports/scale/halfcheetah-dida-1m/trials/HalfCheetah-v5-d5
    if [ ! -e "$dst/dida/seed0/checkpoint.pt" ]; then
        mkdir -p "$dst/dida/seed0" && cp -r "$src/expert" "$dst/"
        cp "$src/dida/seed0/checkpoint.pt" "$dst/dida/seed0/"
    fi
    args=(--envs HalfCheetah-v5 --methods dida --seeds 0 --iterations 100 --eval-every 5) ;;
halfcheetah-dida-buffer50)  # the imitator's data as the lever: the buffer keeps 50 iterations
    # (500k rows) instead of 10, everything else as halfcheetah-dida (seeds 0 1 by default)
    args=(--envs HalfCheetah-v5 --methods dida --seeds ${SEEDS:-0 1} --iterations "${ITER:-50}"
          --eval-every 5 --buffer-iterations 50) ;;
reacher-expert)  # the zoo has no Reacher agent: SAC, undelayed, 25k steps
    exec nice -n 19 "$PY" -m fxdelay control expert train --env Reacher-v5 --steps 25000 \
        --seed 0 >>"reports/scale/logs/$what.log" 2>&1 ;;
mujoco-asac)
    args=(--envs "${ENV:-HalfCheetah-v5}" --methods a-sac --seeds ${SEEDS:-0} --baseline-steps "${STEPS:-30000}"
          --baseline-eval-every 10000 --baseline-checkpoint-every 5000) ;;
*) echo "unknown run $what" >&2; exit 2 ;;
esac
out=reports/scale/${what%-baselines}
[ "$what" = halfcheetah-dida-1m ] && out=reports/scale/halfcheetah-dida-1m
[ "$what" = mujoco-asac ] && out=reports/scale/asac-${ENV:-HalfCheetah-v5}${STEPS:+-$STEPS}
[ "$what" = pendulum-baselines ] && out=reports/scale/pendulum-dida
[ "$what" = pendulum-report ] && out=reports/scale/pendulum-dida
exec nice -n 19 "$PY" -m fxdelay control sweep --runner sequential --out "$out" \
    --eval-episodes 10 "${args[@]}" >>"reports/scale/logs/$what.log" 2>&1
