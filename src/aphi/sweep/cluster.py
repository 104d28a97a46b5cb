"""The sweeps' Dask cluster: a local one or a running scheduler, connected before any work with
every wait bounded (the TCP connection, the handshake, the first worker) and a clear error
naming what is wrong."""

from __future__ import annotations

from typing import Any

from aphi.config.loader import ConfigError

__all__ = ["CONNECT_TIMEOUT_S", "connect", "dask_client", "scheduler_address"]

CONNECT_TIMEOUT_S = 10.0
"""How long connecting to a Dask scheduler (TCP connect and handshake) may take."""


def scheduler_address(address: str) -> tuple[str, int]:
    """``(host, port)`` of a ``tcp://HOST:PORT`` scheduler address; :class:`ConfigError`
    naming what is wrong otherwise (aphi's sweeps connect over plain TCP only)."""
    from urllib.parse import urlsplit

    example = "tcp://HOST:8786"
    if "://" not in address:
        raise ConfigError(f"--scheduler {address!r} must be an address such as {example}")
    scheme = address.split("://", 1)[0].lower()
    if scheme != "tcp":
        raise ConfigError(f"--scheduler {address!r}: scheme {scheme}:// is not supported; "
                          f"aphi connects to a Dask scheduler over plain TCP ({example})")
    try:
        parts = urlsplit(address)
        port = parts.port
    except ValueError as exc:
        raise ConfigError(f"--scheduler {address!r}: {exc} (expected {example})") from None
    host = parts.hostname
    if not host:
        raise ConfigError(f"--scheduler {address!r} has no host (expected {example})")
    if port is None:
        raise ConfigError(f"--scheduler {address!r} has no port (expected {example}; Dask's "
                          "default is 8786)")
    if port == 0 or parts.path not in ("", "/") or parts.query or parts.fragment:
        raise ConfigError(f"--scheduler {address!r} must be exactly tcp://HOST:PORT with a "
                          "port in 1-65535")
    return host, port


def connect(address: str, wait_workers_s: float) -> Any:
    """A Dask client of the scheduler at ``address``: the TCP connection, the handshake and
    the wait for a first worker each bounded in time, with a clear error otherwise."""
    import socket
    import threading

    host, port = scheduler_address(address)
    try:
        with socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S):
            pass
    except OSError as exc:
        raise ConfigError(f"cannot reach the Dask scheduler at {address}: "
                          f"{exc.strerror or exc}") from None
    result: dict[str, Any] = {}

    def connect() -> None:
        from dask.distributed import Client

        try:
            result["client"] = Client(address, timeout=f"{CONNECT_TIMEOUT_S}s")
        except BaseException as exc:  # a non-Dask peer can make the client fail any way
            result["error"] = exc

    t = threading.Thread(target=connect, name="aphi-dask-connect", daemon=True)
    t.start()
    t.join(CONNECT_TIMEOUT_S + 5.0)
    if t.is_alive() or "error" in result:
        why = (f"no answer within {CONNECT_TIMEOUT_S + 5.0:.0f} s" if t.is_alive()
               else f"{type(result['error']).__name__}")
        raise ConfigError(f"cannot connect to the Dask scheduler at {address}: {why}; is a "
                          "Dask scheduler (dask scheduler) listening there?")
    client = result["client"]
    try:
        client.wait_for_workers(1, timeout=wait_workers_s)
    except (TimeoutError, OSError) as exc:
        client.close()
        raise ConfigError(f"the Dask scheduler at {address} has no worker (waited "
                          f"{wait_workers_s:g} s, --wait-workers); start one with "
                          f"`dask worker {address}`") from exc
    return client


def dask_client(workers: int, scheduler: str | None, wait_workers_s: float = 60.0
                ) -> tuple[Any, Any]:
    """``(client, cluster)``: connected before any work, with a clear error if not;
    ``(None, None)`` to run in process.

    Parameters
    ----------
    workers : int
        ``> 0``: a local cluster of that many worker processes (on 127.0.0.1).
    scheduler : str or None
        The address of a running scheduler (``tcp://HOST:PORT``), instead.
    wait_workers_s : float
        How long a scheduler may have no worker (s).
    """
    if not workers and not scheduler:
        return None, None
    if scheduler:
        return connect(scheduler, wait_workers_s), None
    if workers < 0:
        raise ConfigError(f"--workers must be >= 0, got {workers}")
    from dask.distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=None)
    return Client(cluster), cluster
