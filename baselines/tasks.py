"""Independent tasks of a study, run serially or as Ray tasks.

A sweep (the cells of ``ftform robustness``, the policies of ``ftform compare``) is a
list of calls ``fn(*args)`` whose results do not depend on each other or on where they
run: every call fixes its own seeds.  :func:`map_tasks` runs them in this process or,
with ``use_ray=True``, as Ray tasks on a local Ray instance or on the cluster at
``address``, and returns the results in the order of the tasks either way, so a Ray run
gives exactly the serial run's numbers.

Ray is imported only when ``use_ray`` is set (:func:`require_ray`); without it
installed that is a :class:`~baselines.io.UsageError` naming the ``ray`` extra.  A task
that fails is reported with its label (the cell and the seeds): serially the first
failure stops the run, on Ray every task is waited for and all failures are listed
(:class:`TaskError`).  A :class:`~baselines.io.UsageError` raised inside a task (an
unusable checkpoint, say) is raised as itself.

Plain Python at import (no numpy, no ray).
"""
from __future__ import annotations

import importlib.util
import sys
import traceback
from typing import Any, Callable, List, Optional, Sequence, Tuple

from .io import UsageError

__all__ = ["TaskError", "RAY_HELP", "ray_installed", "require_ray", "check_address", "init_ray", "map_tasks"]

RAY_HELP = ("--ray needs Ray: pip install torch==2.13.0 && pip install 'ftform[ray]' "
            "(or pip install -e '.[ray]' in a checkout)")


class TaskError(RuntimeError):
    """One or more tasks of a sweep failed.

    Attributes
    ----------
    failures : list of (str, str)
        The label of each failed task (its cell and seeds) and the error, with the
        task's traceback.
    """

    def __init__(self, failures: Sequence[Tuple[str, str]]):
        self.failures = list(failures)
        head = f"{len(self.failures)} task(s) failed"
        lines = [f"{head}:"] + [f"  task {label}: {msg.strip().splitlines()[-1] if msg.strip() else '?'}"
                                for label, msg in self.failures]
        super().__init__("\n".join(lines))

    def details(self) -> str:
        """Every failure with its full traceback."""
        return "\n\n".join(f"task {label}:\n{msg.rstrip()}" for label, msg in self.failures)


def ray_installed() -> bool:
    """Whether Ray is installed (without importing it)."""
    if "ray" in sys.modules:
        return sys.modules["ray"] is not None
    try:
        return importlib.util.find_spec("ray") is not None
    except (ImportError, ValueError):
        return False


def require_ray():
    """The ``ray`` module, or a :class:`~baselines.io.UsageError` saying how to install it."""
    if not ray_installed():
        raise UsageError(RAY_HELP)
    try:
        import ray
    except ImportError as e:
        raise UsageError(f"{RAY_HELP} (import ray failed: {e})") from None
    return ray


def _bar(total: int, desc: str, enabled: bool):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc=desc, unit="task", file=sys.stderr)


def _serial(fn, tasks, labels, desc, progress) -> List[Any]:
    bar = _bar(len(tasks), desc, progress)
    out = []
    try:
        for args, label in zip(tasks, labels):
            try:
                out.append(fn(*args))
            except (UsageError, KeyboardInterrupt):
                raise
            except Exception as e:
                raise TaskError([(label, traceback.format_exc())]) from e
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return out


#: seconds to wait for a TCP connection to a cluster's address before calling it unreachable
CONNECT_TIMEOUT_S = 10.0


def check_address(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """Refuse a cluster address that is malformed or where nothing accepts a connection.

    ``ray.init`` retries an unreachable ``HOST:PORT`` without end, so the address is tried
    first with one TCP connection.  ``"auto"`` is left to Ray (it fails at once when no
    cluster runs here).

    Raises
    ------
    UsageError
        ``address`` is not ``auto``, ``HOST:PORT`` or ``ray://HOST:PORT``, or no
        connection to it opens within ``timeout`` seconds.
    """
    import socket

    if address == "auto":
        return
    hostport = address[len("ray://"):] if address.startswith("ray://") else address
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UsageError(f"--address {address!r}: expected auto, HOST:PORT or ray://HOST:PORT")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            pass
    except OSError as e:
        raise UsageError(f"--address {address}: cannot join the Ray cluster (no connection within "
                         f"{timeout:g} s: {e})") from None


def init_ray(address: Optional[str] = None, num_cpus: Optional[int] = None) -> bool:
    """Start (``address`` None: a local instance with ``num_cpus`` CPUs, default all) or
    join (``address``: ``"auto"``, ``"HOST:PORT"``, ``"ray://HOST:PORT"``) Ray unless it
    is already initialised; returns whether this call initialised it.

    Raises
    ------
    UsageError
        Ray is not installed, ``num_cpus`` is given with ``address``, or the cluster
        at ``address`` cannot be reached (:func:`check_address`).
    """
    ray = require_ray()
    if ray.is_initialized():
        return False
    if address is not None and num_cpus is not None:
        raise UsageError("--ray-cpus applies to a local Ray instance; a cluster (--address) has its own CPUs")
    if address is not None:
        check_address(address)
    kwargs = dict(include_dashboard=False, logging_level="WARNING")
    try:
        if address is not None:
            ray.init(address=address, **kwargs)
        else:
            ray.init(num_cpus=num_cpus, **kwargs)
    except ConnectionError as e:
        raise UsageError(f"--address {address}: cannot join the Ray cluster ({e})") from None
    return True


def _ray(fn, tasks, labels, desc, progress, address, num_cpus, cpus_per_task) -> List[Any]:
    ray = require_ray()
    started = init_ray(address, num_cpus)
    try:
        remote = ray.remote(num_cpus=cpus_per_task, max_retries=0)(fn)
        refs = [remote.remote(*args) for args in tasks]
        where = {ref: i for i, ref in enumerate(refs)}
        results: List[Any] = [None] * len(refs)
        failures = []
        usage = None
        bar = _bar(len(refs), f"{desc} (ray)", progress)
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    i = where[ref]
                    try:
                        results[i] = ray.get(ref)
                    except ray.exceptions.RayTaskError as e:
                        cause = getattr(e, "cause", None)
                        if isinstance(cause, UsageError) and usage is None:
                            usage = cause
                        failures.append((labels[i], str(e)))
                    except ray.exceptions.RayError as e:  # a worker that died, a lost object …
                        failures.append((labels[i], f"{type(e).__name__}: {e}"))
                    if bar is not None:
                        bar.update(1)
        finally:
            if bar is not None:
                bar.close()
        if usage is not None:
            raise UsageError(str(usage))
        if failures:
            failures.sort(key=lambda f: labels.index(f[0]))
            raise TaskError(failures)
        return results
    finally:
        if started:
            ray.shutdown()


def map_tasks(fn: Callable, tasks: Sequence[Sequence[Any]], labels: Optional[Sequence[str]] = None, *,
              use_ray: bool = False, address: Optional[str] = None, num_cpus: Optional[int] = None,
              desc: str = "tasks", progress: bool = True, cpus_per_task: int = 1) -> List[Any]:
    """``[fn(*args) for args in tasks]``, serially or as Ray tasks.

    Parameters
    ----------
    fn : callable
        A module-level function (Ray ships it to the workers by reference, so it must
        be importable there: install the package on every node of a cluster).
    tasks : sequence of argument tuples
        One call each; arguments and results must be picklable for Ray.
    labels : sequence of str, optional
        What each task is (its cell and seeds), for the progress bar's failures;
        default ``"#k"``.
    use_ray : bool
        Run the calls as Ray tasks of one CPU each.
    address : str, optional
        Join the Ray cluster at this address (``"auto"``, ``"HOST:PORT"``,
        ``"ray://HOST:PORT"``); default a local instance.  An already initialised Ray
        (``ray.init`` done by the caller) is used as it is.
    num_cpus : int, optional
        CPUs of a local instance (default: all of this machine).
    desc : str
        Name of the progress bar (tqdm on stderr, when installed).
    progress : bool
        Show the progress bar.
    cpus_per_task : int
        CPUs Ray reserves for each task (a task that runs threads, such as a timed
        batch step on several threads, asks for as many as it uses, so that no other
        task shares its cores).

    Returns
    -------
    list
        The results, in the order of ``tasks``.

    Raises
    ------
    TaskError
        A task raised (serially: the first one; on Ray: all of them, each with its label).
    UsageError
        Ray is needed and missing, the cluster cannot be joined, or a task raised a
        UsageError.
    """
    tasks = [tuple(t) for t in tasks]
    labels = [f"#{k}" for k in range(len(tasks))] if labels is None else [str(x) for x in labels]
    if len(labels) != len(tasks):
        raise ValueError(f"{len(labels)} labels for {len(tasks)} tasks")
    if not use_ray:
        if address is not None or num_cpus is not None:
            raise UsageError("--address and --ray-cpus need --ray")
        return _serial(fn, tasks, labels, desc, progress)
    if isinstance(cpus_per_task, bool) or not isinstance(cpus_per_task, int) or cpus_per_task < 1:
        raise ValueError(f"cpus_per_task must be an integer >= 1, got {cpus_per_task!r}")
    return _ray(fn, tasks, labels, desc, progress, address, num_cpus, cpus_per_task)
