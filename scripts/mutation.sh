#!/usr/bin/env bash
# Mutation testing of fxdelay's core modules with mutmut (configured in pyproject.toml,
# [tool.mutmut]). Slow (tens of minutes on 2 cores), so not part of CI.
#
#   bash scripts/mutation.sh              # mutate every core module, then print the scores
#   bash scripts/mutation.sh 'fxdelay.backtest.engine*'   # only these mutants (mutmut names)
#   SAMPLE=100 bash scripts/mutation.sh   # a seeded sample of 100 mutants per module
#                                         # (the same names on every run; ~15 min)
#   JOBS=1 bash scripts/mutation.sh       # mutants judged at once (default: all cores)
#
# Results stay in ./mutants (mutmut resumes there: a rerun judges only what is new or
# changed); `mutmut results` lists survivors, `mutmut show NAME` shows one as a diff.
# The per-module table goes to reports/mutation/scores.{csv,md} as well as the terminal.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/python ] || { echo "run scripts/install.sh first" >&2; exit 2; }
. .venv/bin/activate
python -c "import mutmut" 2>/dev/null || python -m pip install --quiet -e ".[mutation]"
# The tests run from a copy of the tree under ./mutants, where ../shared is not beside
# them: point them at it, and import the real-data store once for every mutant.
export FXDELAY_SHARED=${FXDELAY_SHARED:-$(cd .. && pwd)/shared}
[ -d "$FXDELAY_SHARED/data/eurusd/raw" ] || { echo "no real data at $FXDELAY_SHARED" >&2; exit 2; }
store=${FXDELAY_TEST_STORE:-$PWD/.mutation-store}
if [ ! -s "$store/.imported" ]; then
    rm -rf "$store"
    python - "$store" <<'PY'
import sys
sys.path.insert(0, "tests")
from conftest import EURUSD_RAW, series_paths  # the same import as the tests' fixture
from fxdelay.data import import_files
import_files(series_paths(EURUSD_RAW), symbol="EURUSD", data_dir=sys.argv[1])
PY
    date -u +%FT%TZ > "$store/.imported"
fi
export FXDELAY_TEST_STORE=$store OMP_WAIT_POLICY=passive OMP_NUM_THREADS=1
export FXDELAY_EXPERTS=${FXDELAY_EXPERTS:-$FXDELAY_SHARED/experts}  # the zoo agents
unset PYTHONPATH  # the mutated copy, not this tree, must be imported
jobs=${JOBS:-$(nproc)}
if [ -n "${SAMPLE:-}" ]; then
    # mutmut names its mutants while generating them: a first run judging a handful (the
    # first mutant of each engine function) writes every name, then the sample is drawn
    [ -f mutants/fxdelay/backtest/engine.py.meta ] ||
        mutmut run --max-children "$jobs" 'fxdelay.backtest.engine.x_*__mutmut_1'
    mkdir -p reports/mutation
    python scripts/mutation_report.py --sample "$SAMPLE" > reports/mutation/sample.txt
    mutmut run --max-children "$jobs" $(cat reports/mutation/sample.txt)
    python scripts/mutation_report.py --names reports/mutation/sample.txt
else
    mutmut run --max-children "$jobs" "$@"
    python scripts/mutation_report.py
fi
