"""Where a study's jobs run: this process, our own Dask cluster, or the cluster of a scheduler.

`Workers(workers, scheduler)` is a context: with no workers and no scheduler every job runs
here, one after the other, without Dask; else on a `distributed.LocalCluster` of `workers`
processes of this machine (started at the first job, shut down however the study ends) or
on the existing cluster at `scheduler` (workers there need selfmotion installed and the same
paths). `submit` gives a Dask future of one job; `completed` runs jobs and yields their results as
they end. A study that certifies its tasks and then runs them (cosim/studies/suite.py) keeps
one cluster for both.
"""

from __future__ import annotations

import logging
import signal
from collections.abc import Callable, Iterator
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

from selfmotion.cosim.config import ConfigError
from selfmotion.cosim.run.lifetime import die_with_parent, signals_blocked

CONNECT_TIMEOUT_S = 10.0


class StopWithStudy(WorkerPlugin):
    """In each worker process of our LocalCluster: die when the study's process does, even
    by SIGKILL."""

    def setup(self, worker) -> None:  # noqa: ANN001
        die_with_parent()


class Workers:
    """The processes a study's jobs run on (module docstring)."""

    def __init__(self, workers: int, scheduler: str | None) -> None:
        self.workers, self.scheduler = workers, scheduler
        self._client: Any = None
        self._cluster: Any = None

    @property
    def here(self) -> bool:
        """Every job in this process, without Dask."""
        return self.workers == 0 and not self.scheduler

    def __enter__(self) -> Workers:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stops our cluster (and leaves a scheduler's); a later job starts another."""
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        self._client = self._cluster = None

    def submit(self, function: Callable[..., Any], *args: Any) -> Any:  # noqa: ANN401
        """A Dask future of function(*args) (not `here`): its `result()` waits for it
        (raises what it raised)."""
        return self._dask().submit(function, *args, pure=False)

    def completed(self, function: Callable[..., Any], items: list[Any], *args: Any
                  ) -> Iterator[Any]:
        """function(item, *args) for every item, as each ends (in order, here)."""
        if self.here:
            for item in items:
                yield function(item, *args)
            return
        from dask.distributed import as_completed

        futures = [self.submit(function, item, *args) for item in items]
        for future in as_completed(futures):
            yield future.result()

    def _dask(self) -> Any:  # noqa: ANN401 - a dask.distributed.Client
        if self._client is not None:
            return self._client
        import dask
        from dask.distributed import Client, LocalCluster

        if self.scheduler:
            try:
                self._client = Client(self.scheduler, timeout=CONNECT_TIMEOUT_S)
            except Exception as e:  # noqa: BLE001 - whatever answers there is no scheduler
                raise ConfigError(f"--scheduler {self.scheduler}: cannot connect: "
                                  f"{type(e).__name__}: {e}") from None
            return self._client
        # On 127.0.0.1 only, no dashboard, and HTTP servers (which Dask always starts) on
        # free ports that serve nothing. (Forked workers start faster but ran points 2-3x
        # slower here: spawned, Dask's default.)
        # The workers and multiprocessing's resource tracker are started with Ctrl-C and
        # hang-ups blocked: those are the study's to handle (it shuts them down).
        # glibc's malloc trimmed at 64 KB, which Dask's nanny sets for its workers to hand
        # memory back, made each point's stability check 1.7-2x slower here: off.
        with dask.config.set({"distributed.scheduler.http.routes": [],
                              "distributed.worker.http.routes": [],
                              "distributed.nanny.pre-spawn-environ."
                              "MALLOC_TRIM_THRESHOLD_": None}), \
                signals_blocked(signal.SIGINT, signal.SIGHUP):
            self._cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                         processes=True, host="127.0.0.1",
                                         dashboard_address="127.0.0.1:0",
                                         scheduler_kwargs={"dashboard": False},
                                         silence_logs=logging.CRITICAL)
        self._client = Client(self._cluster)
        self._client.register_plugin(StopWithStudy(), name="stop-with-study")
        return self._client
