"""Where units run: in-process, in a local process pool, or on a Ray cluster.

A backend takes an iterable of :class:`~ramrl.experiments.config.UnitSpec` and yields one
:class:`UnitOutcome` per unit as units finish (in any order). It pulls specs from the iterable
lazily, only when a worker is free, so the sweep can claim a unit just before it is dispatched
(two runners on one folder then share the work). A failing unit yields an outcome with its
exception and traceback; it never stops the others.

The unit function runs through :func:`execute_unit` in the worker. It is called as
``fn(spec)``, or ``fn(spec, progress=callback)`` if it has a ``progress`` parameter; the
callback takes the number of episodes finished since the last call (``progress(1)`` after each
episode) and drives the sweep's progress bar. Per-episode progress reaches the bar in-process
and from the local pool; on Ray only whole units are counted.

Usage::

    with LocalBackend(workers=2) as backend:
        for outcome in backend.run(specs):
            if outcome.ok: ...outcome.frame...
            else: print(outcome.traceback)
"""

from __future__ import annotations

import contextlib
import inspect
import multiprocessing
import os
import queue as queue_module
import signal
import sys
import time
import traceback as traceback_module
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, Protocol

import pandas as pd

from ramrl.errors import RamrlError, ValidationError
from ramrl.experiments.config import UnitSpec, resolve_unit_fn

__all__ = [
    "Backend",
    "LocalBackend",
    "ProgressSink",
    "RayBackend",
    "UnitOutcome",
    "WorkerError",
    "MAX_WORKERS",
    "check_workers",
    "execute_unit",
    "make_backend",
    "run_in_pool",
]

#: The most worker processes any ramrl command starts (``--workers`` above it is refused).
MAX_WORKERS = 1024

#: ``sink(unit_key, episodes)``: ``episodes`` more episodes of unit ``(agent, experiment)`` done.
ProgressSink = Callable[[tuple[str, int], int], None]

_POLL = 0.1  # seconds between progress drains while waiting for units
_THROTTLE = 0.2  # seconds between progress messages from one worker


class WorkerError(RamrlError):
    """A unit failed in a way that left no exception object: a worker process died, or the
    exception could not be sent back. The message says which."""


@dataclass
class UnitOutcome:
    """What came back from one unit."""

    spec: UnitSpec
    """The unit."""
    frame: pd.DataFrame | None
    """Its rows, or ``None`` if it failed."""
    error: BaseException | None = None
    """The exception, or ``None`` on success."""
    error_type: str = ""
    """Qualified exception class name, e.g. ``ramrl.errors.ValidationError``."""
    traceback: str = ""
    """The formatted traceback from the worker."""
    wall_time: float = 0.0
    """Seconds the unit function ran in its worker."""

    @property
    def ok(self) -> bool:
        """True when the unit returned rows."""
        return self.error is None and self.frame is not None


class Backend(Protocol):
    """What :func:`ramrl.experiments.sweep.run_sweep` needs from a backend."""

    def run(self, specs: Iterable[UnitSpec],
            progress: ProgressSink | None = None) -> Iterator[UnitOutcome]:
        """Run every spec, yielding outcomes as they finish."""
        ...


# --------------------------------------------------------------------------- worker side

_PROGRESS_QUEUE: Any = None


def _init_worker(progress_queue: Any) -> None:
    # Ctrl-C reaches the whole process group; only the parent handles it, so that an
    # interrupt is never recorded as a unit failure.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    global _PROGRESS_QUEUE
    _PROGRESS_QUEUE = progress_queue
    if progress_queue is not None:
        progress_queue.cancel_join_thread()


class _QueueProgress:
    """Progress callback in a pool worker: batches counts and sends them every ~0.2 s."""

    def __init__(self, key: tuple[str, int], q: Any) -> None:
        self.key, self.q, self.pending, self.last = key, q, 0, time.monotonic()

    def __call__(self, episodes: int = 1) -> None:
        self.pending += int(episodes)
        now = time.monotonic()
        if now - self.last >= _THROTTLE:
            with contextlib.suppress(Exception):
                self.q.put_nowait((self.key, self.pending))
            self.pending, self.last = 0, now


def _qualname(exc: BaseException) -> str:
    cls = type(exc)
    return cls.__name__ if cls.__module__ == "builtins" else f"{cls.__module__}.{cls.__name__}"


def execute_unit(spec: UnitSpec, progress: Callable[[int], None] | None = None
                 ) -> tuple[Any, ...]:
    """Run one unit's function and catch its failure (runs in the worker).

    Returns:
        ``("ok", frame, seconds)`` or ``("error", exception or None, type name, message,
        traceback, seconds)``. The exception is dropped if it does not pickle.
    """
    start = time.perf_counter()
    try:
        fn = resolve_unit_fn(spec.unit_fn)
        if progress is None and _PROGRESS_QUEUE is not None:
            progress = _QueueProgress(spec.key, _PROGRESS_QUEUE)
        if progress is not None and _accepts_progress(fn):
            frame = fn(spec, progress=progress)
        else:
            frame = fn(spec)
        if not isinstance(frame, pd.DataFrame):
            raise ValidationError(f"unit function {spec.unit_fn} must return a pandas "
                                  f"DataFrame, got {type(frame).__name__}")
        return ("ok", frame, time.perf_counter() - start)
    except Exception as exc:
        tb = traceback_module.format_exc()
        sent: BaseException | None = exc
        try:
            import pickle

            pickle.loads(pickle.dumps(exc))
        except Exception:
            sent = None
        return ("error", sent, _qualname(exc), str(exc), tb, time.perf_counter() - start)


def _accepts_progress(fn: Callable[..., Any]) -> bool:
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False
    return "progress" in params or any(p.kind is inspect.Parameter.VAR_KEYWORD
                                       for p in params.values())


def _outcome(spec: UnitSpec, raw: tuple[Any, ...]) -> UnitOutcome:
    if raw[0] == "ok":
        return UnitOutcome(spec=spec, frame=raw[1], wall_time=raw[2])
    _, exc, type_name, message, tb, seconds = raw
    if exc is None:
        exc = WorkerError(f"{type_name}: {message}")
    return UnitOutcome(spec=spec, frame=None, error=exc, error_type=type_name, traceback=tb,
                       wall_time=seconds)


def _failure(spec: UnitSpec, exc: BaseException, note: str = "") -> UnitOutcome:
    tb = "".join(traceback_module.format_exception(exc))
    if note:
        tb += note + "\n"
    return UnitOutcome(spec=spec, frame=None, error=exc, error_type=_qualname(exc),
                       traceback=tb)


# --------------------------------------------------------------------------- local


class LocalBackend:
    """Units on this machine: inline for ``workers=1``, else a process pool.

    The pool uses the ``"spawn"`` start method by default: each worker is a fresh interpreter,
    which behaves the same on Linux, macOS and Windows and is safe in a parent that runs
    threads (tqdm's monitor, numba, Ray). ``"forkserver"`` (POSIX) starts workers faster;
    ``"fork"`` is refused because forking a threaded parent can deadlock. Workers ignore SIGINT;
    on Ctrl-C the parent cancels queued units and terminates the workers. If a worker process
    dies (killed, out of memory), the units that were in flight are reported as failed with
    :class:`WorkerError` and a new pool runs the rest.

    Args:
        workers: number of worker processes (>= 1); ``None`` means ``os.cpu_count()``.
        context: multiprocessing start method, ``"spawn"`` (default) or ``"forkserver"``.
    """

    def __init__(self, workers: int | None = None, context: str = "spawn") -> None:
        if workers is None:
            workers = min(os.cpu_count() or 1, MAX_WORKERS)
        workers = check_workers(workers)
        #: Inline only when one worker was asked for; a pool shrunk to one process (fewer
        #: units than workers) still runs units in a process of their own.
        self.inline = workers == 1
        if context not in ("spawn", "forkserver"):
            raise ValidationError(f"context must be 'spawn' or 'forkserver', got {context!r}")
        self.workers = workers
        self.context = context

    def __enter__(self) -> LocalBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def run(self, specs: Iterable[UnitSpec],
            progress: ProgressSink | None = None) -> Iterator[UnitOutcome]:
        """Run the specs, yielding outcomes as units finish (see :class:`Backend`)."""
        if self.inline:
            yield from self._run_inline(specs, progress)
        else:
            yield from self._run_pool(specs, progress)

    @staticmethod
    def _run_inline(specs: Iterable[UnitSpec],
                    progress: ProgressSink | None) -> Iterator[UnitOutcome]:
        for spec in specs:
            callback = None
            if progress is not None:
                def callback(episodes: int = 1, _key: tuple[str, int] = spec.key) -> None:
                    progress(_key, int(episodes))
            yield _outcome(spec, execute_unit(spec, progress=callback))

    def _new_pool(self, ctx: Any, q: Any) -> ProcessPoolExecutor:
        return _process_pool(self.workers, ctx, q)

    def _run_pool(self, specs: Iterable[UnitSpec],
                  progress: ProgressSink | None) -> Iterator[UnitOutcome]:
        ctx = multiprocessing.get_context(self.context)
        q = ctx.Queue() if progress is not None else None
        pool = self._new_pool(ctx, q)
        in_flight: dict[Future, UnitSpec] = {}
        source = iter(specs)
        exhausted = False
        clean = False
        try:
            while True:
                while not exhausted and len(in_flight) < self.workers:
                    spec = next(source, None)
                    if spec is None:
                        exhausted = True
                        break
                    in_flight[pool.submit(execute_unit, spec)] = spec
                if not in_flight:
                    break
                done, _ = wait(in_flight, timeout=_POLL, return_when=FIRST_COMPLETED)
                _drain(q, progress)
                broken = False
                for future in done:
                    spec = in_flight.pop(future)
                    try:
                        raw = future.result()
                    except BrokenProcessPool as exc:
                        broken = True
                        yield _failure(spec, WorkerError(
                            f"a worker process died while unit ({spec.agent.id}, "
                            f"{spec.experiment}) was running ({exc}); it may have been killed "
                            f"or run out of memory"))
                        continue
                    except Exception as exc:  # e.g. the result did not unpickle
                        yield _failure(spec, exc)
                        continue
                    yield _outcome(spec, raw)
                if broken:
                    for spec in list(in_flight.values()):
                        yield _failure(spec, WorkerError(
                            f"the process pool broke while unit ({spec.agent.id}, "
                            f"{spec.experiment}) was in flight"))
                    in_flight.clear()
                    pool.shutdown(wait=False, cancel_futures=True)
                    pool = self._new_pool(ctx, q)
            _drain(q, progress)
            clean = True
        finally:
            if clean:
                pool.shutdown(wait=True)
            else:  # Ctrl-C, an error in the consumer, or the consumer stopped early
                _terminate_pool(pool)
            if q is not None:
                q.close()
                q.cancel_join_thread()


def check_workers(workers: object, name: str = "workers") -> int:
    """``workers`` as an int in ``[1, MAX_WORKERS]``.

    Raises:
        ValidationError: not an integer, or out of range (the message names ``name``).
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or not (
            1 <= workers <= MAX_WORKERS):
        raise ValidationError(f"{name} must be an integer in [1, {MAX_WORKERS}], got "
                              f"{workers!r}")
    return int(workers)


def _process_pool(workers: int, ctx: Any, q: Any = None) -> ProcessPoolExecutor:
    """The engine's process pool: ``workers`` processes of start method ``ctx`` that ignore
    SIGINT (the parent stops them) and send progress to ``q``."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker,
                               initargs=(q,))


def run_in_pool(fn: Callable[[Any], Any], items: Iterable[Any], workers: int, *,
                context: str = "spawn") -> Iterator[tuple[Any, Any]]:
    """Call ``fn(item)`` for every item on the engine's pool; yield ``(item, result)`` as
    calls finish.

    For work that is not a :class:`UnitSpec` (the robot studies' units): the same pool as
    :class:`LocalBackend` (start method, SIGINT handling, termination on Ctrl-C or error),
    with ``min(workers, len(items))`` processes; inline in this process for ``workers=1``.
    ``fn`` must be a top-level function (it is pickled to the workers).

    Raises:
        ValidationError: ``workers`` is not an integer in ``[1, MAX_WORKERS]``.
        Exception: the first exception of a call, after the pool is stopped.
    """
    workers = check_workers(workers)
    todo = list(items)
    size = min(workers, len(todo))
    if workers == 1 or not todo:
        for item in todo:
            yield item, fn(item)
        return
    pool = _process_pool(size, multiprocessing.get_context(context))
    clean = False
    try:
        futures = {pool.submit(fn, item): item for item in todo}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield futures[future], future.result()
        clean = True
    finally:
        if clean:
            pool.shutdown(wait=True)
        else:
            _terminate_pool(pool)


def _drain(q: Any, progress: ProgressSink | None) -> None:
    if q is None or progress is None:
        return
    while True:
        try:
            key, episodes = q.get_nowait()
        except (queue_module.Empty, OSError, ValueError, EOFError):
            return
        progress(tuple(key), int(episodes))


def _terminate_pool(pool: ProcessPoolExecutor) -> None:
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        with contextlib.suppress(Exception):
            process.terminate()
    for process in processes:
        with contextlib.suppress(Exception):
            process.join(timeout=5)


# --------------------------------------------------------------------------- ray


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise ImportError("the Ray backend needs the optional 'ray' extra: "
                          "pip install 'ramrl[ray]'") from exc
    return ray


class RayBackend:
    """Units as Ray tasks, on a cluster or on a local Ray started for the sweep.

    If Ray is already initialised in this process, that session is used (and left running).
    Otherwise ``ray.init(address=address)`` connects to a cluster when ``address`` or the
    ``RAY_ADDRESS`` environment variable is given, or a local Ray is started with
    ``num_cpus`` CPUs and no dashboard; a Ray started here is shut down when :meth:`run`
    ends. A local Ray gets this process's ``sys.path`` as ``PYTHONPATH`` so that workers can
    import the unit function; on a cluster, ship code with ``runtime_env``.

    Each unit is one task with ``num_cpus=1``. At most ``max_in_flight`` tasks are queued at a
    time (default: the cluster's CPUs), so that units are claimed only when they can start.
    Progress is reported per unit, not per episode.

    Args:
        address: Ray cluster address (e.g. ``"ray://head:10001"`` or ``"auto"``), or ``None``.
        num_cpus: CPUs of a local Ray (``None``: all).
        max_in_flight: tasks submitted at once (``None``: the cluster's CPU count).
        runtime_env: passed to ``ray.init``.

    Raises:
        ImportError: Ray is not installed (``pip install 'ramrl[ray]'``), raised by :meth:`run`.
    """

    def __init__(self, address: str | None = None, *, num_cpus: int | None = None,
                 max_in_flight: int | None = None,
                 runtime_env: dict[str, Any] | None = None) -> None:
        for name, value in (("num_cpus", num_cpus), ("max_in_flight", max_in_flight)):
            if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                      or value < 1):
                raise ValidationError(f"{name} must be an integer >= 1 or None, got {value!r}")
        self.address = address
        self.num_cpus = num_cpus
        self.max_in_flight = max_in_flight
        self.runtime_env = runtime_env

    def __enter__(self) -> RayBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def _init(self, ray: Any) -> bool:
        if ray.is_initialized():
            return False
        address = self.address or os.environ.get("RAY_ADDRESS") or None
        if address:
            ray.init(address=address, runtime_env=self.runtime_env)
        else:
            runtime_env = dict(self.runtime_env or {})
            env_vars = dict(runtime_env.get("env_vars", {}))
            env_vars.setdefault("PYTHONPATH", os.pathsep.join(
                p for p in sys.path if p and os.path.isdir(p)))
            runtime_env["env_vars"] = env_vars
            ray.init(num_cpus=self.num_cpus, include_dashboard=False,
                     runtime_env=runtime_env)
        return True

    def run(self, specs: Iterable[UnitSpec],
            progress: ProgressSink | None = None) -> Iterator[UnitOutcome]:
        """Run the specs as Ray tasks, yielding outcomes as they finish."""
        ray = _import_ray()
        started = self._init(ray)
        clean = False
        in_flight: dict[Any, UnitSpec] = {}
        try:
            remote = ray.remote(num_cpus=1)(execute_unit)
            limit = self.max_in_flight or max(1, int(ray.cluster_resources().get("CPU", 1)))
            source = iter(specs)
            exhausted = False
            while True:
                while not exhausted and len(in_flight) < limit:
                    spec = next(source, None)
                    if spec is None:
                        exhausted = True
                        break
                    in_flight[remote.remote(spec)] = spec
                if not in_flight:
                    break
                done, _ = ray.wait(list(in_flight), num_returns=1, timeout=1.0)
                for ref in done:
                    spec = in_flight.pop(ref)
                    try:
                        raw = ray.get(ref)
                    except Exception as exc:  # worker died, task cancelled, unpickling
                        yield _failure(spec, WorkerError(f"Ray task of unit ({spec.agent.id}, "
                                                         f"{spec.experiment}) failed: {exc}"))
                        continue
                    yield _outcome(spec, raw)
            clean = True
        finally:
            if not clean:
                for ref in in_flight:
                    with contextlib.suppress(Exception):
                        ray.cancel(ref, force=True)
            if started:
                ray.shutdown()


def make_backend(backend: str | Backend = "local", *, workers: int | None = None,
                 address: str | None = None) -> Backend:
    """A backend by name: ``"local"`` (:class:`LocalBackend`) or ``"ray"`` (:class:`RayBackend`;
    ``workers`` sets ``num_cpus`` of a local Ray). An object with a ``run`` method is returned
    as is.

    Raises:
        ValidationError: an unknown name, or ``workers`` not in ``[1, MAX_WORKERS]``.
    """
    if not isinstance(backend, str):
        if not callable(getattr(backend, "run", None)):
            raise ValidationError(f"backend must be 'local', 'ray' or a Backend, got "
                                  f"{backend!r}")
        return backend
    if backend == "local":
        return LocalBackend(workers)
    if backend == "ray":
        return RayBackend(address, num_cpus=None if workers is None else check_workers(workers))
    raise ValidationError(f"backend must be 'local' or 'ray', got {backend!r}")
