"""Benchmark sequences as Ray tasks (``sglafollow benchmark --ray-address ADDRESS``), and the Ray session the
tuning's Ray backend shares.

Each sequence is one Ray task (one CPU) running the task function the caller passes
(:func:`sim_replay.benchmarking.benchmark.ray_task`, around the same per-sequence function the local worker
processes run); the task returns boxes, times, scores (and the flight record through the link) and the calling
process writes the files. This module knows nothing of the benchmark itself, so the benchmark may import it and
not the other way round. What the cluster needs: this project installed on every node (the same version), and
the sequences' image files readable at the same paths on every node (synthetic sequences travel as their recipe
and are re-rendered by the task). Ray is optional: ``pip install sglafollow[cluster]``.
"""
from __future__ import annotations

import contextlib
from typing import Any, Callable, Iterator

from common.errors import UserError
from sim_replay.datasets.sequence import Sequence

INSTALL_HINT = "pip install sglafollow[cluster]  (or: pip install 'ray>=2.9')"


def require_ray() -> Any:
    """The ``ray`` module, or a :class:`UserError` naming the missing package and the extra to install."""
    try:
        import ray
    except ImportError:
        raise UserError(f"--ray-address needs the Python package 'ray', which is not installed; install it with: "
                        f"{INSTALL_HINT}") from None
    return ray


def run_on_ray(address: str, task: Callable[[Sequence, Any], tuple[str, Any]], sequences: list[Sequence],
               config: Any) -> Iterator[Any]:
    """Run ``task(sequence, config)`` for each of ``sequences`` on the Ray cluster at ``address`` and yield the
    outputs in completion order.

    ``task`` (a module-level function, so that Ray can ship it) returns ``("ok", output)``, or
    ``("error", (message, sequence name))`` for a user error, raised here as a :class:`DatasetError` (a clean
    message rather than a remote traceback).

    ``address`` is passed to ``ray.init``: ``auto`` (the cluster this machine belongs to), ``HOST:6379``,
    ``ray://HOST:10001`` (Ray Client), or ``local`` (start a new Ray instance on this machine). A Ray session
    this function starts is shut down at the end; one already running in the process is kept. The first error
    cancels the tasks not yet finished.
    """
    from sim_replay.datasets.errors import DatasetError

    with ray_session(address) as ray:
        remote = ray.remote(num_cpus=1)(task)
        pending = [remote.remote(seq, config) for seq in sequences]
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                kind, value = ray.get(ready[0])
                if kind == "error":
                    raise DatasetError(*value)
                yield value
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise


@contextlib.contextmanager
def ray_session(address: str) -> Iterator[Any]:
    """The ``ray`` module, connected to the cluster at ``address`` for the ``with`` block.

    ``address`` is passed to ``ray.init``: ``auto``, ``HOST:6379``, ``ray://HOST:10001`` or ``local`` (a new
    Ray instance on this machine, without dashboard). A session this function starts is shut down at the end;
    one already running in the process is kept. A cluster that cannot be reached is a :class:`UserError`."""
    ray = require_ray()
    started = not ray.is_initialized()
    if started:
        kwargs: dict[str, Any] = {"include_dashboard": False} if address == "local" else {}
        try:
            ray.init(address=address, log_to_driver=False, **kwargs)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise UserError(f"--ray-address {address}: cannot connect to a Ray cluster: {exc}") from None
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()
