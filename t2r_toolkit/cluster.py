"""Joining a Ray cluster for ``--ray auto|local|HOST:PORT`` (``t2r teach --fleet``, ``t2r eval``): the one place
that turns the option into ``ray.init``, with one-line errors where no cluster answers. Imported only with
``--ray`` (the ``ray`` extra)."""

from __future__ import annotations

from pathlib import Path

from t2r_toolkit.errors import T2RError


def require_ray() -> None:
    """A one-line error where Ray (the ``ray`` extra) is not installed."""
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        raise T2RError("--ray needs Ray: pip install 't2r-toolkit[ray]' (or pip install 'ray>=2.40')")


def absolute_retargeter(retargeter: str) -> str:
    """``teacher:RUN``/``student:RUN`` with RUN absolute: a worker's working folder is not the driver's."""
    kind, _, arg = retargeter.partition(":")
    if kind in ("teacher", "student") and arg and Path(arg).exists():
        return f"{kind}:{Path(arg).resolve()}"
    return retargeter


def task_error(exc: BaseException, name: str) -> T2RError:
    """A failed Ray task's error (its cause, where Ray wrapped it) as one line naming ``name`` (its file)."""
    cause = getattr(exc, "cause", None) or exc
    lines = str(cause).strip().splitlines()
    line = lines[0] if lines else type(cause).__name__
    return T2RError(line if name in line else f"{name}: {line}")


def connect(address: str) -> None:
    """Join a Ray cluster: ``auto`` (the one ``ray start --head`` started on this machine, or ``RAY_ADDRESS``),
    ``local`` (start a Ray instance here, every CPU of this machine) or an address (``HOST:6379``,
    ``ray://HOST:10001``). Nothing to do where this process has joined one already."""
    require_ray()
    import ray

    if ray.is_initialized():
        return
    if address == "auto":  # RAY_ADDRESS, else the last cluster `ray start` started here (a stale one hangs Ray)
        found = _auto_address()
        if found is not None:
            _check_reachable(found, given="auto")
    elif address != "local":
        _check_reachable(address)
    try:
        # "local": a new instance even where a cluster runs here (ray.init() would join that one)
        ray.init(address=address, include_dashboard=False if address == "local" else None, log_to_driver=False)
    except ConnectionError as exc:
        raise T2RError(f"--ray {address}: no Ray cluster there ({str(exc).splitlines()[0]}); start one with "
                       "`ray start --head`, or pass --ray local to start one on this machine") from None


def _auto_address() -> str | None:
    """The address ``ray.init(address="auto")`` would join (Ray's own lookup), or None where it finds none."""
    try:
        from ray._private.services import canonicalize_bootstrap_address

        return canonicalize_bootstrap_address("auto")
    except Exception:  # noqa: BLE001 - a private helper: where it moved or fails, ray.init reports the problem
        return None


def _check_reachable(address: str, timeout_s: float = 5.0, given: str | None = None) -> None:
    """Fail in seconds where nothing listens at ``HOST:PORT`` (Ray itself retries its GCS for minutes)."""
    import socket

    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise T2RError(f"--ray {address}: expected auto, local or HOST:PORT (ray://HOST:PORT for Ray Client)")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        where = f"{given} ({address})" if given else address
        raise T2RError(f"--ray {where}: nothing answers there ({exc.strerror or exc}); start the head with "
                       "`ray start --head` and pass the address it prints, or --ray local") from None
