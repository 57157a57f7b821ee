"""A Dask cluster in the test's own interpreter, for `rigctl batch analyze --scheduler ADDRESS`.

One worker thread behind a real scheduler on loopback TCP: the batch connects to it as to any
running cluster (``--scheduler``), submits its tasks and writes its outputs, without starting
the processes of a ``LocalCluster`` of its own (an interpreter, a forkserver that imports the
analysis stack, a worker process: ~6 s of CPU for each batch). The worker runs the analysis in
this interpreter, where it is loaded already. One thread: the tasks draw figures, and
matplotlib is not made for two threads at once.

The tests of the batch's own local cluster (``--workers``, worker processes) start it as a
user does: ``tests/test_batch_cli.py``.
"""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def thread_cluster() -> Iterator[str]:
    """A running scheduler with one single-threaded worker in this process; its address."""
    from dask.distributed import Client, LocalCluster
    from distributed.utils import offload

    cluster = LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp://",
        host="127.0.0.1",
        # no dashboard; its HTTP server on a free port: the other worker of the suite may be
        # running one of these too, and a taken default port is a warning (an error in pytest)
        dashboard_address="127.0.0.1:0",
        scheduler_kwargs={"dashboard": False},
    )
    try:
        # start the threads dask keeps for the rest of the process (the worker's task thread,
        # the thread that deserialises large messages) now, not inside a command: tests/
        # conftest.py run_cli checks that a command leaves no thread of its own behind
        with Client(cluster) as client:
            assert client.submit(abs, -1).result() == 1
        asyncio.run(offload(abs, -1))
        yield cluster.scheduler_address
    finally:
        cluster.close()
