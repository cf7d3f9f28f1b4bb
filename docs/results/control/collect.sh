#!/usr/bin/env bash
# Copy the small result files of the at-scale runs (reports/scale/<run>/) here: each task's
# results.json / curves.csv / PNG / manifest.json, the sweep's summary.csv and manifest, and
# every finished trial's result.json + manifest.json (no checkpoints, no policies).
# `collect.sh ../../../reports/ctrl` copies the issue 21/22 runs of run_ctrl.sh instead, with
# a run.json naming the commit each was launched from.
set -euo pipefail
cd "$(dirname "$0")"
src=${1:-../../../reports/scale}
for run in "$src"/*/; do
    name=$(basename "$run")
    [ "$name" = logs ] && continue
    [ -f "$run/manifest.json" ] || continue  # the sweep's aggregate is written last
    # run.json is written once: a later collect of the same folder (more seeds) keeps the
    # command and note written beside it
    if [ -f "$src/$name.commit" ] && [ ! -f "$name/run.json" ]; then
        mkdir -p "$name"
        printf '{"commit": "%s", "launched_by": "docs/results/control/run_ctrl.sh (the case and its variables are in the folder name: see that script)"}\n' \
            "$(cat "$src/$name.commit")" > "$name/run.json"
    fi
    (cd "$run" && find . -path ./trials -prune -o -type f \
        \( -name '*.json' -o -name '*.csv' -o -name '*.png' \) -print) | while read -r f; do
        mkdir -p "$name/$(dirname "$f")" && cp "$run/$f" "$name/$f"
    done
    [ -d "$run/trials" ] || continue
    (cd "$run" && find trials -type f \( -name result.json -o -name manifest.json \) \
        -not -path '*/ckpt/*') | while read -r f; do
        mkdir -p "$name/$(dirname "$f")" && cp "$run/$f" "$name/$f"
    done
done
