"""Jobs as Ray tasks, each declaring its resources (``num_cpus`` = the job's threads).

The same code path serves a local instance (started here, ``num_cpus`` CPUs) and an
existing cluster (``address="auto"`` or ``"HOST:PORT"``). Workers must be able to import
fxdelay (installed, or on ``PYTHONPATH``, which local workers inherit) and, on a
multi-node cluster, the grid's root folder must be on a filesystem every node shares: each
job writes its own files and checkpoints there.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fxdelay.runners.base import Job, OnResult, _check_unique, execute, is_finished


def _remote_execute(job: Job, folder: str) -> Any:
    return execute(job, Path(folder))


class RayRunner:
    """Submit every unfinished job as one Ray task; collect results as they finish."""

    name = "ray"

    def __init__(self, *, address: str | None = None, num_cpus: int | None = None) -> None:
        self.address = address
        self.num_cpus = num_cpus
        self.cluster: dict[str, Any] = {}

    def describe(self) -> dict[str, Any]:
        """The address asked for and the cluster met (nodes, CPUs) on the last run that
        submitted work: on a real cluster the manifest says so, not just "ray"."""
        return {"name": self.name, "address": self.address or "local", **self.cluster}

    def _init(self) -> bool:
        """Start or join Ray; returns whether this runner started it (and must stop it)."""
        import ray

        if ray.is_initialized():
            return False
        kwargs: dict[str, Any] = {
            "include_dashboard": False,
            "log_to_driver": True,
            "configure_logging": False,
        }
        if self.address is not None:
            ray.init(address=self.address, **kwargs)
        else:
            # workers inherit this process's environment (PYTHONPATH included); keep each
            # job's BLAS/OpenMP pools at its declared size
            env = {"OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY", "passive")}
            ray.init(num_cpus=self.num_cpus, runtime_env={"env_vars": env}, **kwargs)
        return True

    def run(self, jobs: Sequence[Job], root: Path, on_result: OnResult | None = None) -> list[Any]:
        import ray

        _check_unique(jobs)
        results: dict[int, Any] = {}
        todo: list[int] = []
        for k, job in enumerate(jobs):
            folder = root / job.name
            if is_finished(folder):
                results[k] = job.load(folder)
                if on_result is not None:
                    on_result(job, results[k])
            else:
                todo.append(k)
        if todo:
            started = self._init()
            nodes = [n for n in ray.nodes() if n.get("Alive")]
            self.cluster = {
                "nodes": len(nodes),
                "cluster_cpus": float(ray.cluster_resources().get("CPU", 0.0)),
                "ray_version": ray.__version__,
            }
            try:
                pending = {
                    ray.remote(num_cpus=jobs[k].threads, max_retries=0)(_remote_execute).remote(
                        jobs[k], str((root / jobs[k].name).resolve())
                    ): k
                    for k in todo
                }
                while pending:
                    done, _ = ray.wait(list(pending), num_returns=1)
                    k = pending.pop(done[0])
                    results[k] = ray.get(done[0])
                    if on_result is not None:
                        on_result(jobs[k], results[k])
            finally:
                if started:
                    ray.shutdown()
        return [results[k] for k in range(len(jobs))]
