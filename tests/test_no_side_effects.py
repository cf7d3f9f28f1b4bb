"""Importing fxdelay changes nothing in the process: the OpenMP wait policy is set only
where work is started (the CLI's main, explicitly), never as an import side effect."""

from __future__ import annotations

import os
import subprocess
import sys

CODE = """
import os
import fxdelay, fxdelay.pipeline, fxdelay.control.dida, fxdelay.cli.main
assert "OMP_WAIT_POLICY" not in os.environ, "importing fxdelay set OMP_WAIT_POLICY"
from fxdelay.common.threads import passive_openmp
passive_openmp()
assert os.environ["OMP_WAIT_POLICY"] == "passive"
"""


def test_importing_fxdelay_sets_no_environment_variable():
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    out = subprocess.run([sys.executable, "-c", CODE], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def test_an_explicit_wait_policy_is_kept(monkeypatch):
    from fxdelay.common.threads import passive_openmp

    monkeypatch.setenv("OMP_WAIT_POLICY", "active")
    passive_openmp()
    assert os.environ["OMP_WAIT_POLICY"] == "active"
