"""Campaigns on a Dask distributed cluster (the optional extra ``distributed``).

``rfob simulate --runs N --scheduler ADDRESS`` and ``rfob sweep --scheduler
ADDRESS`` hand their batches to :func:`runner`, which submits them to the
cluster's workers, at most a bounded number in flight, and yields each
outcome as it completes; the caller folds it in at once, so the client's
memory does not grow with the number of batches.  Every batch's result
depends only on its inputs (Monte Carlo runs on ``(seed, run index)``), so
a distributed campaign is bit-identical to the local one.

Dask is imported only here, and this module only when ``--scheduler`` is
given: the start-up of every other command is unchanged.  The workers must
have rfob installed (the same version as the client).
"""

from __future__ import annotations

import threading
from typing import Any, Callable, Iterable, Iterator

from rfob_cli.errors import ClusterError, MissingExtraError
from rfob_cli.loop.validation import scheduler_address

__all__ = ["INSTALL_HINT", "CONNECT_TIMEOUT_S", "connect", "runner", "cancel_all"]

INSTALL_HINT = "pip install '.[distributed]'"
CONNECT_TIMEOUT_S = 10.0
"""Seconds to wait for the scheduler before giving up."""

# (client, futures in flight) of the campaigns running now; cancel_all() on SIGINT/SIGTERM
_ACTIVE: list[tuple[Any, set]] = []
_LOCK = threading.Lock()


def connect(address: str, timeout: float = CONNECT_TIMEOUT_S) -> Any:
    """A ``distributed.Client`` connected to the scheduler at ``address``.

    Parameters
    ----------
    address : str
        ``tcp://HOST:PORT`` (or ``HOST:PORT``), as printed by ``dask scheduler``.
    timeout : float
        Seconds to wait for the connection.

    Returns
    -------
    distributed.Client

    Raises
    ------
    MissingExtraError
        Dask distributed is not installed (the message gives the install command).
    ParameterError
        The address is malformed (:func:`~rfob_cli.loop.validation.scheduler_address`).
    ClusterError
        No scheduler answered within ``timeout``, or the cluster has no worker.

    Examples
    --------
    A malformed address fails at once, before any connection is tried:

    >>> connect("localhost")
    Traceback (most recent call last):
    ...
    rfob_cli.errors.ParameterError: scheduler: missing HOST or PORT: expected tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786), got 'localhost'
    """
    try:
        from distributed import Client
    except ImportError:
        raise MissingExtraError(f"--scheduler needs Dask distributed: {INSTALL_HINT}") from None
    address = scheduler_address("scheduler", address)
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ClusterError(f"--scheduler {address}: no Dask scheduler reached within {timeout:g} s ({first})") from None
    try:
        client.wait_for_workers(1, timeout=timeout)
    except (OSError, TimeoutError):
        client.close()
        raise ClusterError(f"--scheduler {address}: the cluster has no worker after {timeout:g} s") from None
    return client


def runner(client: Any, in_flight: int | None = None) -> Callable[[Callable, Any, Iterable[tuple]], Iterator]:
    """A runner for :func:`~rfob_cli.simulation.montecarlo.monte_carlo` and :func:`~rfob_cli.synthesis.sweep.sweep`.

    ``run(fn, context, spans)`` scatters ``context`` to the workers once,
    submits ``fn(context, *span)`` for the spans (at most ``in_flight`` at a
    time, default twice the cluster's threads) and yields each result as it
    completes.  When the consumer stops (an error, Ctrl-C, the generator
    closed) the futures still in flight are cancelled.

    Parameters
    ----------
    client : distributed.Client
    in_flight : int, optional

    Returns
    -------
    callable

    Examples
    --------
    The client is used only when the runner runs (here it would be a
    ``distributed.Client``, e.g. from :func:`connect`):

    >>> run = runner(client=None)
    >>> callable(run)
    True
    """

    def run(fn: Callable, context: Any, spans: Iterable[tuple]) -> Iterator:
        from distributed import as_completed

        limit = in_flight or max(2, 2 * sum(client.nthreads().values()))
        spans = iter(spans)
        live: set = set()
        entry = (client, live)
        with _LOCK:
            _ACTIVE.append(entry)
        try:
            ctx = client.scatter(context, broadcast=True, hash=False)
            queue: Any = as_completed(loop=client.loop)  # this client's (it is not the default client)

            def submit() -> bool:
                span = next(spans, None)
                if span is None:
                    return False
                fut = client.submit(fn, ctx, *span, pure=False)
                live.add(fut)
                queue.add(fut)
                return True

            while len(live) < limit and submit():
                pass
            for fut in queue:
                live.discard(fut)
                result = fut.result()  # a worker's exception is raised here
                fut.release()
                submit()
                yield result
        finally:
            with _LOCK:
                if entry in _ACTIVE:
                    _ACTIVE.remove(entry)
            if live:
                client.cancel(list(live))
                live.clear()

    return run


def cancel_all(timeout: float = 2.0) -> None:
    """Cancel every campaign's futures in flight and close its client (SIGINT/SIGTERM).

    Called from the CLI's signal handler, in the main thread, before it exits.
    """
    with _LOCK:
        active = list(_ACTIVE)
        _ACTIVE.clear()
    for client, live in active:
        try:
            if live:
                client.cancel(list(live))
            client.close(timeout=timeout)
        except Exception:  # noqa: BLE001 - exiting anyway; the scheduler drops a lost client's futures
            pass
