"""Monte-Carlo studies on a Dask cluster (optional extra ``morphquad[distributed]``).

Each chunk of a study is one task: a pure function of (scenario, study size, chunk index,
chunk size, seed, vary specification) to the chunk's result
(:func:`morphquad.montecarlo.compute_chunk`), run by the executor of :func:`dask_executor`
given to :func:`morphquad.montecarlo.run_study`. This module does not import the study:
the study is given the executor. Tasks are submitted with ``retries=2``, so a
chunk whose worker dies is rerun elsewhere; the driver writes each chunk to disk as it
arrives, so an interrupted study resumes from the chunks on disk like a local one. Because a
run depends only on its own seed and every chunk is computed with the same padded size, the
result equals the single-process one exactly.

Usage::

    from morphquad.distributed import dask_executor
    from morphquad.montecarlo import run_study

    with dask_executor(workers=4) as ex:                   # or scheduler="tcp://host:8786"
        run_study(scenario, 10_000, "out", executor=ex)

    morphquad montecarlo hover --runs 10000 --workers 4          # local cluster of 4 processes
    morphquad montecarlo hover --runs 10000 --scheduler tcp://host:8786
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from .errors import ConfigError

__all__ = [
    "CONNECT_TIMEOUT_S",
    "DaskExecutor",
    "check_scheduler_address",
    "connect",
    "dask_executor",
    "local_cluster",
]

CONNECT_TIMEOUT_S = 5.0
"""Seconds to wait for a scheduler before giving up (an unreachable address fails fast)."""

_ADDRESS = re.compile(r"(tcp|tls|ucx|ws|wss|inproc)://(\[[0-9a-fA-F:]+\]|[^\s:/\[\]]+):(\d{1,5})/?")
_FIX = (
    "start a scheduler with `dask scheduler` (it prints its address, e.g. tcp://10.0.0.5:8786) "
    "and workers with `dask worker ADDRESS`, or use --workers N for a local cluster"
)


def check_scheduler_address(address: str) -> str:
    """Return ``address`` if it is ``PROTOCOL://HOST:PORT`` (e.g. ``tcp://10.0.0.5:8786``).

    Raises:
        ConfigError: a malformed address (no protocol, no port, a port out of range).
    """
    m = _ADDRESS.fullmatch(address.strip()) if isinstance(address, str) else None
    if m is None or not 0 < int(m.group(3)) < 65536:
        raise ConfigError(
            "scheduler",
            address,
            "a Dask scheduler address PROTOCOL://HOST:PORT, e.g. tcp://10.0.0.5:8786",
            _FIX,
        )
    return address.strip()


def connect(address: str, timeout: float = CONNECT_TIMEOUT_S) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address``, within ``timeout`` seconds.

    Raises:
        ConfigError: a malformed address, or no scheduler answered there in time.
    """
    from distributed import Client

    address = check_scheduler_address(address)
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError) as err:
        raise ConfigError(
            "scheduler",
            address,
            f"a running Dask scheduler (none answered within {timeout:g} s: {err})",
            _FIX,
        ) from None
    except Exception as err:  # noqa: BLE001 (something answered, but not a Dask scheduler)
        raise ConfigError(
            "scheduler",
            address,
            "a running Dask scheduler (something answered there, but not as a Dask scheduler: "
            f"{type(err).__name__})",
            _FIX,
        ) from None


def _check_workers(workers: object) -> int:
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError("workers", workers, "an integer >= 1 (worker processes)")
    return workers


def local_cluster(workers: int) -> Any:
    """A ``distributed.LocalCluster`` of ``workers`` single-threaded processes on loopback."""
    from distributed import LocalCluster

    _check_workers(workers)
    return LocalCluster(
        n_workers=workers,
        processes=True,
        threads_per_worker=1,
        host="127.0.0.1",
        dashboard_address=None,
    )


class DaskExecutor:
    """An executor for :func:`morphquad.montecarlo.run_study` that runs chunks on Dask.

    Made by :func:`dask_executor`. Called as ``executor(task, chunk_indices)`` it submits one
    task per chunk and yields ``(index, result)`` as they complete (in any order); a task whose
    worker dies is retried up to ``retries`` times. It connects (or starts its local cluster)
    on entering ``with`` or on the first call, and :meth:`close` (leaving ``with``) closes only
    what it opened itself: a client given to it stays open.
    """

    def __init__(
        self,
        client: Any = None,
        *,
        workers: int | None = None,
        scheduler: str | None = None,
        retries: int = 2,
    ) -> None:
        given = [x is not None for x in (client, scheduler, workers)]
        if sum(given) != 1:
            raise ConfigError(
                "workers/scheduler",
                {"workers": workers, "scheduler": scheduler, "client": client},
                "exactly one of workers, scheduler or client",
            )
        if scheduler is not None:
            scheduler = check_scheduler_address(scheduler)  # before anything starts
        if workers is not None:
            _check_workers(workers)
        self.client, self.retries = client, retries
        self.workers, self.scheduler = workers, scheduler
        self._own_client = client is None
        self._cluster: Any = None

    def open(self) -> DaskExecutor:
        """Connect to the scheduler or start the local cluster (once); return ``self``."""
        if self.client is None:
            if self.workers is not None:
                from distributed import Client

                self._cluster = local_cluster(self.workers)
                self.client = Client(self._cluster)
            else:
                self.client = connect(str(self.scheduler))
        return self

    def close(self) -> None:
        """Close the client and cluster this executor opened (a given client stays open)."""
        if self._own_client and self.client is not None:
            self.client.close()
            self.client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def __enter__(self) -> DaskExecutor:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __call__(
        self, task: Callable[[int], dict[str, Any]], todo: Sequence[int]
    ) -> Iterator[tuple[int, dict[str, Any]]]:
        """Submit each chunk of ``todo`` to Dask and yield the results as they finish.

        Args:
            task: ``chunk index -> chunk result`` (picklable: it runs on the workers).
            todo: the chunk indices to compute.

        Yields:
            ``(index, result)`` in the order the chunks finish.
        """
        if not todo:
            return
        from distributed import as_completed

        client = self.open().client
        futures = {
            client.submit(
                task, c, retries=self.retries, pure=False, key=f"morphquad-chunk-{c}-{id(task)}"
            ): c
            for c in todo
        }
        try:
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
        finally:
            for fut in futures:
                fut.release()


def dask_executor(
    client: Any = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    retries: int = 2,
) -> DaskExecutor:
    """A Dask executor for ``run_study(scenario, n_runs, out, executor=...)``.

    Give exactly one of ``client`` (an existing ``distributed.Client``, left open),
    ``scheduler`` (its address, ``PROTOCOL://HOST:PORT``; an unreachable one fails within
    :data:`CONNECT_TIMEOUT_S`) or ``workers`` (a local cluster of that many processes). Use it
    in ``with`` so that the client and cluster it opens are closed afterwards::

        with dask_executor(workers=4) as ex:
            result = run_study(scenario, 10_000, "out", executor=ex)

    Args:
        client: an existing ``distributed.Client`` (left open on exit).
        workers: the number of processes of a local cluster, >= 1.
        scheduler: the address of a running scheduler, ``PROTOCOL://HOST:PORT``.
        retries: how often a chunk whose worker died is resubmitted.

    Raises:
        ConfigError: not exactly one of the three, a malformed address or ``workers < 1``
            (at once); no scheduler answering (on entering ``with`` or the first call).
    """
    return DaskExecutor(client, workers=workers, scheduler=scheduler, retries=retries)
