"""A tiny real-data configuration for the cache tests (damage, kills, concurrent runs),
as a RunConfig and as the CLI options that give the same configuration hash."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from fxdelay.backtest.uncertainty import BootstrapConfig
from fxdelay.learning.dida import DIDAConfig
from fxdelay.learning.fqi import FQIConfig
from fxdelay.market import MarketConfig
from fxdelay.pipeline import RunConfig

REPO = Path(__file__).resolve().parents[1]

TINY = RunConfig(
    market=MarketConfig(session_start="07:00", session_end="08:00"),
    fqi=FQIConfig(iterations=4),
    dida=DIDAConfig(iterations=4, imitator="xgboost"),
    train_years=(2016,),
    validation_year=2018,
    seeds=(0,),
    decompose=False,
    delayed_fqi=False,  # the damage tests are the expert's and DIDA's (delayed FQI is an expert)
    bootstrap=BootstrapConfig(n_resamples=199),
)
TINY_ARGS = [
    "--session",
    "07:00-08:00",
    "--fqi-iterations",
    "4",
    "--dida-iterations",
    "4",
    "--train",
    "2016",
    "--validation",
    "2018",
    "--seeds",
    "0",
    "--imitator",
    "xgboost",
    "--no-decompose",
    "--no-delayed-fqi",
    "--resamples",
    "199",
]

# Runs the CLI in a fresh interpreter and SIGKILLs it (no cleanup, no handler) the moment
# its progress output contains a given text: a kill at a known instant mid-stage.
KILLER = """
import os, signal, sys
from fxdelay.cli.main import main
pattern = sys.argv[1]
real = sys.stderr
class Killer:
    def write(self, s):
        real.write(s)
        real.flush()
        if pattern in s:
            os.kill(os.getpid(), signal.SIGKILL)
        return len(s)
    def flush(self):
        real.flush()
sys.stderr = Killer()
raise SystemExit(main(sys.argv[2:]))
"""


def env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO), "OMP_WAIT_POLICY": "passive"}


def cli(*args: str, kill_at: str | None = None, wait: bool = True):
    """``python -m fxdelay ARGS`` (or the killer wrapper); the finished process, or the
    running one with ``wait=False``."""
    cmd = (
        [sys.executable, "-c", KILLER, kill_at, *args]
        if kill_at
        else [sys.executable, "-m", "fxdelay", *args]
    )
    if not wait:
        return subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env()
        )
    return subprocess.run(cmd, capture_output=True, text=True, env=env(), timeout=300)


def stores(data_dir, reports) -> list[str]:
    return ["--data-dir", str(data_dir), "--reports-dir", str(reports)]
