"""The Dask cluster a batch runs on: a local one of worker processes, or an existing one."""

from __future__ import annotations

import contextlib
import logging
import os
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from tcmap_cli._signals import sigint_ignored
from tcmap_cli.errors import InputError

__all__ = ["BLAS_ENV", "open_client"]

#: Set in every local worker process before numpy loads: one BLAS/OpenMP thread each (the
#: per-frame linear algebra is small; more threads only cost, and the workers share the cores).
BLAS_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _probe(address: str, timeout_s: float) -> None:
    """Fail fast on a TCP address nothing listens on (the client would retry until timeout).

    Raises
    ------
    OSError
        Connection refused or timed out.
    ValueError
        Not ``tcp://host:port`` (other protocols are left to the client).
    """
    scheme, _, rest = address.rpartition("://")
    if scheme not in ("", "tcp"):
        return
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit():
        msg = f"expected tcp://host:port or a scheduler file, got {address!r}"
        raise ValueError(msg)
    with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
        pass


@contextlib.contextmanager
def open_client(
    workers: int | None = None, scheduler: str | None = None, *, timeout_s: float = 30.0
) -> Iterator[Any]:
    """A :class:`distributed.Client`: on ``scheduler`` if given, else on a new local cluster.

    Parameters
    ----------
    workers : local worker processes, one thread each (default: the machine's cores).
    scheduler : an existing scheduler's address (``tcp://host:8786``) or scheduler file.
    timeout_s : how long to wait for the scheduler and for a first worker.

    Raises
    ------
    InputError
        Both given, or the scheduler cannot be reached or has no worker.
    """
    from distributed import Client, LocalCluster

    if workers is not None and scheduler is not None:
        msg = "--workers starts a local cluster; with --scheduler the cluster has its workers"
        raise InputError(msg)
    for name in ("distributed", "distributed.worker", "distributed.nanny", "distributed.core"):
        logging.getLogger(name).setLevel(logging.ERROR)
    if scheduler is None:
        n = workers or os.cpu_count() or 1
        with sigint_ignored():  # the worker processes inherit it: Ctrl-C is the client's
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                scheduler_kwargs={"dashboard_address": ":0"},  # its HTTP server: any free port
                env=BLAS_ENV,
                silence_logs=logging.ERROR,
            )
        with cluster, Client(cluster) as client:
            yield client
        return
    kw: dict[str, Any] = (
        {"scheduler_file": scheduler} if Path(scheduler).is_file() else {"address": scheduler}
    )
    try:
        if "address" in kw:
            _probe(scheduler, timeout_s)
        client = Client(timeout=timeout_s, **kw)
    except (OSError, TimeoutError, ValueError) as err:
        msg = f"{scheduler}: cannot reach the Dask scheduler: {err}"
        raise InputError(msg) from err
    with client:
        try:
            client.wait_for_workers(1, timeout=timeout_s)
        except TimeoutError as err:
            msg = f"{scheduler}: no Dask worker connected within {timeout_s:.0f} s"
            raise InputError(msg) from err
        yield client
