"""Run a sweep: every (agent, experiment) unit once, resumable, in parallel.

:func:`run_sweep` lists the units of a config, skips the ones a results folder already holds
(valid completion markers), claims each remaining unit just before it is dispatched (so two
runners on one folder share the work and finish each unit exactly once), runs them on a backend
(:mod:`ramrl.experiments.backends`), and stores each unit atomically the moment it arrives
(:mod:`ramrl.experiments.storage`). A failing unit is recorded with its traceback and does not
stop the others. At the end ``episodes.parquet`` / ``episodes.csv`` hold every finished unit
and the manifest says whether the sweep is complete.

Resuming is running the same call again: finished units are kept, damaged ones are set aside
and redone, and the final rows equal those of an uninterrupted run (all columns but
``wall_time``), because each unit's rows depend only on its spec and seeds.

Example::

    config = load_config("sweep.toml")
    report = run_sweep(config, "results/sweep", workers=2)
    if not report.ok:
        print(report.summary()); sys.exit(1)
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ramrl.errors import ConfigError, ResultsError, ValidationError
from ramrl.experiments.backends import Backend, LocalBackend, UnitOutcome, make_backend
from ramrl.experiments.config import SweepConfig, UnitSpec, resolve_priors
from ramrl.experiments.preflight import check_runnable
from ramrl.experiments.storage import ResultsDir, load_results, validate_unit_frame

__all__ = ["SweepReport", "UnitFailure", "run_sweep"]


@dataclass(frozen=True)
class UnitFailure:
    """A unit that failed in this run."""

    agent: str
    """Agent id."""
    experiment: int
    """Experiment index."""
    error_type: str
    """Qualified exception class name."""
    message: str
    """The exception message."""
    traceback: str
    """The formatted traceback from the worker (also in ``exp-NNN.failed.json``)."""


@dataclass
class SweepReport:
    """What one :func:`run_sweep` call did."""

    out_dir: Path
    """The results folder."""
    total: int
    """Units in the config."""
    done: list[tuple[str, int]] = field(default_factory=list)
    """Units computed and stored by this call."""
    skipped: list[tuple[str, int]] = field(default_factory=list)
    """Units that were already finished (not recomputed)."""
    failed: list[UnitFailure] = field(default_factory=list)
    """Units whose function raised (recorded in ``exp-NNN.failed.json``)."""
    busy: list[tuple[str, int]] = field(default_factory=list)
    """Units another live runner was working on (left to it)."""
    complete: bool = False
    """True when every unit of the config is finished in the folder."""
    experiments: dict[str, int] = field(default_factory=dict)
    """Finished experiments per agent in the folder at the end."""

    @property
    def ok(self) -> bool:
        """No unit failed and the sweep is complete."""
        return not self.failed and self.complete

    def failure_message(self) -> str | None:
        """The message a command ends with when units failed (``None`` if none did)."""
        if not self.failed:
            return None
        lines = [f"{len(self.failed)} unit(s) failed (tracebacks in {self.out_dir}/units/*/"
                 f"*.failed.json):"]
        lines += [f"  {f.agent} experiment {f.experiment}: {f.error_type}: {f.message}"
                  for f in self.failed]
        return "\n".join(lines)

    def busy_message(self) -> str | None:
        """The note a command prints when units were left to another runner (else ``None``)."""
        if not self.busy:
            return None
        units = ", ".join(f"{a}/{e}" for a, e in self.busy)
        return (f"{len(self.busy)} unit(s) were busy in another runner on {self.out_dir} and "
                f"left to it ({units}); the results are incomplete until it finishes them "
                f"(rerun this command afterwards to collect them)")

    def summary(self) -> str:
        """A short human-readable summary, with the first line of each failure."""
        lines = [f"{self.out_dir}: {len(self.done)} units run, {len(self.skipped)} already "
                 f"done, {len(self.failed)} failed, {len(self.busy)} left to another runner; "
                 f"{'complete' if self.complete else 'INCOMPLETE'} ({self.total} units)"]
        for agent, count in self.experiments.items():
            lines.append(f"  {agent}: {count} experiments finished")
        for f in self.failed:
            lines.append(f"  FAILED ({f.agent}, experiment {f.experiment}): {f.error_type}: "
                         f"{f.message}")
        if self.failed:
            lines.append("  tracebacks: units/<agent>/exp-NNN.failed.json; rerun the same "
                         "command to retry the failed units")
        return "\n".join(lines)


class _Progress:
    """A tqdm bar over episodes, with units done / total in its description."""

    def __init__(self, enabled: bool, units: list[UnitSpec],
                 finished: set[tuple[str, int]]) -> None:
        self.episodes = {u.key: u.agent.episodes for u in units}
        self.seen: dict[tuple[str, int], int] = {}
        self.total_units = len(units)
        self.units_done = len(finished)
        self.bar = None
        if enabled:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=sum(self.episodes.values()),
                            initial=sum(self.episodes[k] for k in finished), unit="ep",
                            desc=self._desc(), dynamic_ncols=True, file=sys.stderr)

    def _desc(self) -> str:
        return f"units {self.units_done}/{self.total_units}"

    def episodes_done(self, key: tuple[str, int], count: int) -> None:
        if self.bar is None:
            return
        room = self.episodes.get(key, 0) - self.seen.get(key, 0)
        count = max(0, min(count, room))
        if count:
            self.seen[key] = self.seen.get(key, 0) + count
            self.bar.update(count)

    def unit_done(self, key: tuple[str, int], finished: bool) -> None:
        if finished:
            self.units_done += 1
            self.episodes_done(key, self.episodes.get(key, 0))
        elif self.bar is not None:  # a failed unit's episodes will not come; drop them
            self.bar.total -= self.episodes.get(key, 0)
            self.bar.n -= self.seen.pop(key, 0)
            self.episodes[key] = 0
        if self.bar is not None:
            self.bar.set_description_str(self._desc(), refresh=False)
            self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_sweep(config: SweepConfig, out_dir: str | Path, *, workers: int | None = None,
              backend: str | Backend = "local", address: str | None = None,
              fresh: bool = False, extend: bool = False, progress: bool = True,
              trusted_only: bool = False) -> SweepReport:
    """Run every unit of ``config`` that ``out_dir`` does not hold yet.

    Args:
        config: the sweep.
        out_dir: results folder (created if missing).
        workers: worker processes for ``"local"`` (``None``: all CPUs, 1: inline in this
            process) or CPUs of a local Ray.
        backend: ``"local"``, ``"ray"``, or a backend object with a ``run`` method.
        address: Ray cluster address (``None``: ``RAY_ADDRESS`` or a local Ray).
        fresh: move an existing results folder aside and start empty.
        extend: allow a stored config with fewer experiments or agents.
        progress: show a progress bar on stderr.
        trusted_only: refuse a config whose unit function is not ramrl's own or whose
            environment id would import a module (see :mod:`ramrl.experiments.preflight`).

    Returns:
        A :class:`SweepReport`; ``report.ok`` is false if a unit failed or units are missing.

    Raises:
        ConfigError: before anything is written: ``config`` is not a SweepConfig, its
            ``unit_fn`` cannot be imported, or (for ramrl's own unit function) its environment
            or a learner cannot be built from its kind and parameters
            (:func:`ramrl.experiments.preflight.check_runnable`; file, line and key named).
        ResultsError: unwritable folder, config drift, or a failed write (e.g. disk full);
            finished units stay intact and the same call resumes.
        KeyboardInterrupt: after stopping the workers and releasing claims; finished units
            are intact.
    """
    if not isinstance(config, SweepConfig):
        raise ConfigError(f"config must be a SweepConfig, got {type(config).__name__}")
    # A prior file's content becomes part of the config (and of its hash) before anything.
    config = resolve_priors(config, Path.cwd())
    check_runnable(config, trusted_only=trusted_only)  # before any file is written
    runner = make_backend(backend, workers=workers, address=address)
    results = ResultsDir(out_dir).prepare(config, fresh=fresh, extend=extend)
    units = config.units()
    report = SweepReport(out_dir=results.path, total=len(units))
    finished = {u.key for u in units if results.unit_state(u).status == "finished"}
    if isinstance(runner, LocalBackend):  # never more worker processes than units to run
        runner.workers = max(1, min(runner.workers, len(units) - len(finished)))
    report.skipped.extend(u.key for u in units if u.key in finished)
    for spec in units:
        if spec.key in finished:
            results.clear_stale_claim(spec)
    bar = _Progress(progress, units, finished)
    status = "interrupted"

    def claimed() -> Iterator[UnitSpec]:
        for spec in units:
            if spec.key in finished:
                continue
            state = results.claim(spec)
            if state == "claimed":
                yield spec
            elif state == "finished":  # another runner finished it meanwhile
                report.skipped.append(spec.key)
                bar.unit_done(spec.key, True)
            else:
                report.busy.append(spec.key)

    try:
        outcomes = runner.run(claimed(), progress=bar.episodes_done)
        try:
            for outcome in outcomes:
                _store(results, outcome, report)
                bar.unit_done(outcome.spec.key, outcome.spec.key in report.done)
        finally:
            close = getattr(outcomes, "close", None)
            if close is not None:
                close()
        status = "finished"
    except ResultsError:
        status = "stopped by a storage error"
        raise
    finally:
        bar.close()
        results.release_all()
        if status != "finished":
            try:
                results.update_manifest(status)
            except (ResultsError, OSError):
                pass
    loaded = load_results(results.path)
    report.experiments = dict(loaded.experiments)
    report.complete = loaded.complete
    with results.lock():
        results.write_episodes(loaded.episodes)
    results.update_manifest("complete" if report.complete else "incomplete",
                            counts=_counts(report, loaded.experiments))
    return report


def _store(results: ResultsDir, outcome: UnitOutcome, report: SweepReport) -> None:
    spec = outcome.spec
    try:
        if outcome.ok:
            try:
                frame = validate_unit_frame(spec, outcome.frame)
            except ValidationError as exc:
                import traceback

                _record_failure(results, report, spec, type(exc).__name__, str(exc),
                                "".join(traceback.format_exception(exc)))
                return
            results.write_unit(spec, frame)  # ResultsError (e.g. disk full) stops the sweep
            report.done.append(spec.key)
        else:
            _record_failure(results, report, spec, outcome.error_type,
                            str(outcome.error) if outcome.error is not None else "",
                            outcome.traceback)
    finally:
        results.release(spec)


def _record_failure(results: ResultsDir, report: SweepReport, spec: UnitSpec,
                    error_type: str, message: str, traceback: str) -> None:
    report.failed.append(UnitFailure(agent=spec.agent.id, experiment=spec.experiment,
                                     error_type=error_type, message=message,
                                     traceback=traceback))
    results.write_failure(spec, error_type, message, traceback)


def _counts(report: SweepReport, experiments: dict[str, int]) -> dict[str, Any]:
    return {"total": report.total, "finished": sum(experiments.values()),
            "per_agent": experiments, "failed_last_run": [[f.agent, f.experiment]
                                                          for f in report.failed],
            "pid": os.getpid()}
