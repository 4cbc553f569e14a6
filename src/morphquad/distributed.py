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

from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .montecarlo.batch import BatchResult
from .montecarlo.study import run_study
from .sim import Scenario

__all__ = ["dask_executor", "local_cluster", "run_study_distributed"]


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
) -> BatchResult:
    """:func:`morphquad.montecarlo.run_study` with its chunks run on Dask.

    Give exactly one of ``client`` (an existing ``distributed.Client``), ``scheduler`` (its
    address) or ``workers`` (start a local cluster of that many processes, closed afterwards).
    """
    given = [x is not None for x in (client, scheduler, workers)]
    if sum(given) != 1:
        raise ConfigError(
            "workers/scheduler",
            {"workers": workers, "scheduler": scheduler, "client": client},
            "exactly one of workers, scheduler or client",
        )
    from distributed import Client

    cluster = None
    own = client is None
    if client is None:
        if workers is not None:
            cluster = local_cluster(workers)
            client = Client(cluster)
        else:
            client = Client(scheduler)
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
        )
    finally:
        if own:
            client.close()
        if cluster is not None:
            cluster.close()
