"""Running independent jobs on the local cores, with a progress bar, results in job order."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context

from drake_base.progress import progress_bar


def run_parallel(jobs: Sequence[tuple[Callable, tuple]], workers: int | None = None,
                 desc: str = "") -> list:
    """``[fn(*args) for fn, args in jobs]`` in spawned processes (Drake is not fork-safe); the
    bar advances as jobs finish, whatever their order."""
    workers = workers or os.cpu_count() or 1
    if workers == 1:
        return [fn(*args) for fn, args in progress_bar(jobs, desc=desc)]
    results: list = [None] * len(jobs)
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(fn, *args): k for k, (fn, args) in enumerate(jobs)}
        for future in progress_bar(as_completed(futures), total=len(jobs), desc=desc):
            results[futures[future]] = future.result()
    return results
