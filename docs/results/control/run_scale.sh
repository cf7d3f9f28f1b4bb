#!/usr/bin/env bash
# The at-scale control runs of issue 13, as launched (each line resumable: rerun it after a
# kill and it continues from the last finished iteration / trial). Outputs go to
# reports/scale/<name>/; the small result files are copied to docs/results/control/.
set -euo pipefail
cd "$(dirname "$0")/../../.."
export PYTHONPATH=$PWD OMP_WAIT_POLICY=passive
PY=${PY:-/work/main/.venv/bin/python}
mkdir -p reports/scale/logs
what=${1:?usage: run_scale.sh pendulum-dida|halfcheetah-dida|walker2d-dida|pendulum-baselines|mujoco-asac}
case "$what" in
pendulum-dida)  # 5 seeds x 25 iterations x 10,000 steps = 250k steps
    args=(--envs Pendulum-v1 --methods dida --seeds 0 1 2 3 4 --iterations 25) ;;
pendulum-baselines)  # same folder: the DIDA trials are reused, the baselines added
    args=(--envs Pendulum-v1 --methods dida a-sac m-sac --seeds 0 1 2 3 4 --iterations 25
          --baseline-steps "${STEPS:-50000}" --baseline-eval-every 5000) ;;
halfcheetah-dida|walker2d-dida)  # 3 seeds x 50 iterations x 10,000 steps = 500k steps
    env=$([ "$what" = halfcheetah-dida ] && echo HalfCheetah-v5 || echo Walker2d-v5)
    args=(--envs "$env" --methods dida --seeds 0 1 2 --iterations 50 --eval-every 5) ;;
mujoco-asac)
    args=(--envs "${ENV:-HalfCheetah-v5}" --methods a-sac --seeds 0 --baseline-steps "${STEPS:-30000}"
          --baseline-eval-every 5000 --baseline-checkpoint-every 5000) ;;
*) echo "unknown run $what" >&2; exit 2 ;;
esac
out=reports/scale/${what%-baselines}
[ "$what" = pendulum-baselines ] && out=reports/scale/pendulum-dida
exec nice -n 19 "$PY" -m fxdelay control sweep --runner sequential --out "$out" \
    --eval-episodes 10 "${args[@]}" >>"reports/scale/logs/$what.log" 2>&1
