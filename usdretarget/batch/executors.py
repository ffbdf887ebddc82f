"""Where a batch's tasks run: a local process pool, or a Dask distributed cluster.

Both are ``concurrent.futures.Executor``\\ s (Dask's through ``Client.get_executor``), so one scheduling loop
drives either. Local workers are started with the ``spawn`` method: every worker is a fresh interpreter (USD is
not written from several threads, and nothing is inherited from the parent).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import contextmanager
from typing import Iterator

from usdretarget.errors import InputError

DISTRIBUTED_EXTRA = "pip install 'usdretarget[distributed]'"


def default_workers() -> int:
    """The CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


@contextmanager
def local_executor(workers: int) -> Iterator[Executor]:
    """A pool of ``workers`` spawned processes (even for one worker, so results never depend on the count)."""
    from usdretarget.batch.worker import init_worker

    if workers < 1:
        raise InputError(f"--workers must be at least 1 (got {workers})")
    level = logging.getLogger("usdretarget").getEffectiveLevel()
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=init_worker, initargs=(level,))
    try:
        yield pool
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


@contextmanager
def dask_executor(address: str) -> Iterator[Executor]:
    """An executor submitting to the Dask scheduler at ``address`` (InputError when the ``distributed`` extra is
    not installed or the scheduler does not answer)."""
    try:
        from distributed import Client
    except ImportError as exc:
        raise InputError(f"--scheduler needs Dask distributed, which is not installed ({exc.name}): "
                         f"{DISTRIBUTED_EXTRA}") from exc
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--scheduler {address}: cannot connect to a Dask scheduler ({exc})") from exc
    try:
        yield client.get_executor(pure=False)
    finally:
        client.close()
