"""Monte-Carlo studies on a Dask cluster (optional extra ``morphquad[distributed]``).

Each chunk of a study is one task: a pure function of (scenario, study size, chunk index,
chunk size, seed, vary specification) to the chunk's result
(:func:`morphquad.montecarlo.compute_chunk`). Tasks are submitted with ``retries=2``, so a
chunk whose worker dies is rerun elsewhere; the driver writes each chunk to disk as it
arrives, so an interrupted study resumes from the chunks on disk like a local one. Because a
run depends only on its own seed and every chunk is computed with the same padded size, the
result equals the single-process one exactly.

Usage::

    morphquad montecarlo hover --runs 10000 --workers 4          # local cluster of 4 processes
    morphquad montecarlo hover --runs 10000 --scheduler tcp://host:8786
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .montecarlo.batch import BatchResult
from .montecarlo.study import run_study
from .sim import Scenario

__all__ = ["connect", "dask_executor", "local_cluster", "run_study_distributed"]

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


def local_cluster(workers: int) -> Any:
    """A ``distributed.LocalCluster`` of ``workers`` single-threaded processes on loopback."""
    from distributed import LocalCluster

    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError("workers", workers, "an integer >= 1 (worker processes)")
    return LocalCluster(
        n_workers=workers,
        processes=True,
        threads_per_worker=1,
        host="127.0.0.1",
        dashboard_address=None,
    )


def dask_executor(
    client: Any, retries: int = 2
) -> Callable[
    [Callable[[int], dict[str, Any]], Sequence[int]], Iterator[tuple[int, dict[str, Any]]]
]:
    """An executor for :func:`morphquad.montecarlo.run_study` that runs chunks on ``client``.

    Results are yielded as they complete (in any order); a task whose worker dies is retried up
    to ``retries`` times.
    """
    from distributed import as_completed

    def run(
        task: Callable[[int], dict[str, Any]], todo: Sequence[int]
    ) -> Iterator[tuple[int, dict[str, Any]]]:
        if not todo:
            return
        futures = {
            client.submit(
                task, c, retries=retries, pure=False, key=f"morphquad-chunk-{c}-{id(task)}"
            ): c
            for c in todo
        }
        try:
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
        finally:
            for fut in futures:
                fut.release()

    return run


def run_study_distributed(
    scenario: Scenario,
    n_runs: int,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    seed: int = 0,
    vary: Mapping[str, str] | Sequence[str] | None = None,
    chunk_size: int | None = None,
    progress: bool = True,
    max_chunks: int | None = None,
    scenario_source: str | None = None,
    figures: bool = True,
    layout: str = "auto",
    overwrite: bool = False,
) -> BatchResult:
    """:func:`morphquad.montecarlo.run_study` with its chunks run on Dask.

    Give exactly one of ``client`` (an existing ``distributed.Client``), ``scheduler`` (its
    address, ``PROTOCOL://HOST:PORT``; an unreachable one fails within
    :data:`CONNECT_TIMEOUT_S`) or ``workers`` (start a local cluster of that many processes,
    closed afterwards).
    """
    given = [x is not None for x in (client, scheduler, workers)]
    if sum(given) != 1:
        raise ConfigError(
            "workers/scheduler",
            {"workers": workers, "scheduler": scheduler, "client": client},
            "exactly one of workers, scheduler or client",
        )
    if scheduler is not None:
        check_scheduler_address(scheduler)  # before anything starts
    from distributed import Client

    cluster = None
    own = client is None
    if client is None:
        if workers is not None:
            cluster = local_cluster(workers)
            client = Client(cluster)
        else:
            client = connect(str(scheduler))
    try:
        return run_study(
            scenario,
            n_runs,
            out,
            seed=seed,
            vary=vary,
            chunk_size=chunk_size,
            progress=progress,
            max_chunks=max_chunks,
            scenario_source=scenario_source,
            executor=dask_executor(client),
            figures=figures,
            layout=layout,  # type: ignore[arg-type]
            overwrite=overwrite,
        )
    finally:
        if own:
            client.close()
        if cluster is not None:
            cluster.close()
