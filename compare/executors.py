"""The executors of a campaign: generators of (unit, result or exception) over its units of work.

- ``serial``: in this process.
- ``processes``: a ``concurrent.futures.ProcessPoolExecutor`` of ``jobs`` workers (default all
  cores), started with "spawn" and one BLAS/OpenMP thread each.
- ``dask``: a running cluster at ``scheduler`` ("tcp://host:8786"; its workers need northbench
  installed), else a ``LocalCluster(n_workers=jobs or 2, threads_per_worker=1)``. Each unit is its own
  task (a key derived from its content, pure=False); results stream back with ``as_completed``.

Only ``IN_FLIGHT_PER_WORKER`` units per worker are in flight, so memory does not grow with the number
of runs; compare.runner writes each result as it arrives.
"""

from __future__ import annotations

import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from .campaign import content_hash
from .execute import execute_unit

EXECUTORS = ("serial", "processes", "dask")
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1"}
IN_FLIGHT_PER_WORKER = 2


def _iter_serial(units):
    for u in units:
        try:
            res = execute_unit(u)
        except Exception as e:  # outside any estimator: a bug, reported, the campaign goes on
            res = e
        yield u, res


def _worker_init():
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C


class _ThreadEnv:
    """Set one-thread BLAS/OpenMP variables while workers are being spawned (they inherit them)."""

    def __enter__(self):
        self.saved = {k: os.environ.get(k) for k in THREAD_ENV}
        os.environ.update(THREAD_ENV)
        return self

    def __exit__(self, *exc):
        for k, v in self.saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        return False


def _iter_processes(units, jobs):
    import multiprocessing as mp

    jobs = jobs or os.cpu_count() or 1
    limit = jobs * IN_FLIGHT_PER_WORKER
    with _ThreadEnv():
        ex = ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn"), initializer=_worker_init)
        pending: dict = {}
        it = iter(units)
        exhausted = False
        try:
            while True:
                while not exhausted and len(pending) < limit:
                    try:
                        u = next(it)
                    except StopIteration:
                        exhausted = True
                        break
                    pending[ex.submit(execute_unit, u)] = u
                if not pending:
                    break
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    u = pending.pop(f)
                    try:
                        res = f.result()
                    except Exception as e:  # e.g. a worker killed by a crash in native code
                        res = e
                    yield u, res
        except BaseException:
            for f in pending:
                f.cancel()
            procs = list(getattr(ex, "_processes", {}).values())
            ex.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                try:
                    p.terminate()
                except Exception:
                    pass
            raise
        else:
            ex.shutdown(wait=True)


def _iter_dask(units, jobs, scheduler):
    import logging

    from distributed import Client, LocalCluster, as_completed

    cluster = None
    with _ThreadEnv():
        if scheduler:
            try:
                client = Client(scheduler, timeout="20s")
            except Exception as e:
                raise ValueError(f"--scheduler {scheduler}: cannot connect to the Dask scheduler ({' '.join(str(e).split())})") from None
        else:
            cluster = LocalCluster(
                n_workers=jobs or 2,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            client = Client(cluster)
    try:
        nworkers = max(1, len(client.scheduler_info().get("workers", {})) or (jobs or 2))
        limit = nworkers * IN_FLIGHT_PER_WORKER
        it = iter(units)
        owner: dict = {}

        def submit():
            try:
                u = next(it)
            except StopIteration:
                return None
            key = f"northbench-unit-{u.id}-{content_hash([t.key for t in u.tasks], 12)}"
            f = client.submit(execute_unit, u, key=key, pure=False)
            owner[f.key] = u
            return f

        first = [f for f in (submit() for _ in range(limit)) if f is not None]
        ac = as_completed(first)
        for f in ac:
            u = owner.pop(f.key)
            try:
                res = f.result()
            except Exception as e:
                res = e
            f.release()
            nxt = submit()
            if nxt is not None:
                ac.add(nxt)
            yield u, res
    finally:
        try:
            client.close()
        except Exception:
            pass
        if cluster is not None:
            try:
                cluster.close()
            except Exception:
                pass


def iter_units(units, executor: str = "processes", jobs=None, scheduler=None):
    """(unit, result) pairs of ``units`` computed on ``executor`` (serial, processes or dask), as they
    finish; a result is the unit's rows or the exception that stopped it."""
    if executor == "serial":
        return _iter_serial(units)
    if executor == "processes":
        return _iter_processes(units, jobs)
    if executor == "dask":
        return _iter_dask(units, jobs, scheduler)
    raise ValueError(f"executor: expected one of {', '.join(EXECUTORS)}, got {executor!r}")
