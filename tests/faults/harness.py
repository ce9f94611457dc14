"""Run one fault case: an ``errp-irl`` command in a child process, a fault injected, a verdict.

A :class:`Fault` is one row of the table in :mod:`faults.cases`: the command line, what is
injected (a bad config value or file, a file-size limit, a signal once the command runs, a
stream set up around it), the exit status and the one line expected on stderr, and a check
that nothing was lost. :func:`run_fault` runs it against a source tree (``tree`` goes first
on ``PYTHONPATH``, so the same row runs against ``main`` and a branch) and returns an
:class:`Outcome`: exit status, seconds, whether a traceback was printed, whether it hung,
what was lost.
"""

from __future__ import annotations

import contextlib
import os
import re
import resource
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import psutil

if TYPE_CHECKING:
    import app.synth.subject

#: Folder of the real recordings (``../shared/data`` beside the checkout).
SHARED_DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
#: This checkout.
TREE = Path(__file__).resolve().parents[2]


@dataclass
class Context:
    """What a case's ``setup`` and ``check`` see."""

    tmp: Path
    uid: str
    tree: Path
    env: dict[str, str]
    background: list[subprocess.Popen] = field(default_factory=list)
    subjects: list[app.synth.subject.SyntheticSubject] = field(default_factory=list)  # .synth
    proc: subprocess.Popen | None = None  # the command, once it runs (for ``until``)
    children: set[int] = field(default_factory=set)  # the command's child processes
    notes: dict[str, object] = field(default_factory=dict)

    def values(self) -> dict[str, str]:
        return {"tmp": str(self.tmp), "uid": self.uid, "data": str(SHARED_DATA)}

    def errp_irl(self, *argv: str) -> subprocess.Popen:
        """Start another ``errp-irl`` process beside the case (a synthetic source...).

        Its stderr goes to a file (a pipe nobody reads could block it): :meth:`stderr_of`.
        """
        log = (self.tmp / f".background-{len(self.background)}.err").open("w")
        proc = subprocess.Popen(
            [sys.executable, "-m", "app.cli", *argv],
            env=self.env,
            cwd=self.tmp,
            stdout=subprocess.DEVNULL,
            stderr=log,
            text=True,
        )
        log.close()
        self.background.append(proc)
        return proc

    def synth(self, name: str, *, seed: int = 0, **kwargs) -> app.synth.subject.SyntheticSubject:
        """Start the synthetic subject in this process, streaming ``name`` (what ``errp-irl
        synth --name NAME`` streams; ``kwargs`` are :class:`~app.synth.subject.SyntheticSubject`'s).

        A source is equipment around the command under test, not the command: started here it
        costs no interpreter start-up (about 1.3 CPU-s and 2-4 s of a row's wall time), and the
        command still hears it over LSL from another process. Rows that stop or signal the
        source itself use :meth:`errp_irl` instead. Stopped when the row ends.
        """
        from app.synth.subject import SyntheticSubject

        subject = SyntheticSubject(np.random.default_rng(seed), name=name, **kwargs)
        self.subjects.append(subject)
        return subject.start()

    def stderr_of(self, proc: subprocess.Popen) -> str:
        """What a background process wrote to stderr so far."""
        k = self.background.index(proc)
        return (self.tmp / f".background-{k}.err").read_text()


@dataclass(frozen=True)
class Fault:
    """One row of the fault table.

    ``argv`` items are formatted with ``{tmp}``, ``{uid}`` and ``{data}``. ``exit`` is the
    expected status; ``line`` a regular expression the last stderr line must match (a row
    stopped by its ``signal``: ``errp-irl COMMAND: stopped by SIGNAME`` unless given).
    """

    id: str
    argv: tuple[str, ...]
    exit: int
    line: str = ""
    what: str = ""  # the injected fault, for the table
    files: Mapping[str, str | bytes] = field(default_factory=dict)
    setup: Callable[[Context], None] | None = None
    check: Callable[[Context, Outcome], str | None] | None = None  # "what was lost" or None
    signal: int | None = None  # sent once ``ready`` matched stderr, after ``after`` seconds
    ready: str = ""
    until: Callable[[Context], bool] | None = None  # ...and once this holds (setup done...)
    after: float = 0.0
    stop_within: float = 2.0
    fsize: int | None = None  # RLIMIT_FSIZE of the command, bytes
    umask: int | None = None  # the command's umask (0: everything world-writable)
    env: Mapping[str, str] = field(default_factory=dict)  # more environment for the command
    timeout: float = 60.0
    slow: bool = False
    lsl: bool = False
    realdata: bool = False  # needs ``{data}`` (skipped where the real recordings are absent)


@dataclass
class Outcome:
    """How a case ended."""

    returncode: int | None
    seconds: float
    stderr: str
    stop_seconds: float | None = None  # signal to exit
    hung: bool = False
    lost: str | None = None
    problems: list[str] = field(default_factory=list)

    @property
    def traceback(self) -> bool:
        return "Traceback (most recent call last)" in self.stderr

    @property
    def last_line(self) -> str:
        lines = [ln for ln in self.stderr.strip().splitlines() if ln.strip()]
        return lines[-1] if lines else ""

    @property
    def ok(self) -> bool:
        return not self.problems

    def verdict(self) -> str:
        """One cell of the table."""
        if self.ok:
            return "ok"
        return "; ".join(self.problems)


def child_env(tree: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree)
    env.setdefault("QT_QPA_PLATFORM", "offscreen")
    env["PYTHONUNBUFFERED"] = "1"
    # The rows judge exits, lines and files, not speed: one BLAS/OpenMP thread per command keeps
    # the commands of parallel rows (xdist on 2 cores) from spinning threads against each other
    # (calibrate: 9.0 s wall with OpenBLAS's 2 threads, 5.6 s with 1, at load 4).
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")
    return env


def run_fault(case: Fault, tmp: Path, tree: Path = TREE) -> Outcome:
    """Run ``case`` in ``tmp`` against the code of ``tree``."""
    ctx = Context(tmp=tmp, uid=f"f{uuid.uuid4().hex[:8]}", tree=tree, env=child_env(tree))
    for name, content in case.files.items():
        path = tmp / name.format(**ctx.values())
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content.format(**ctx.values()))
    try:
        if case.setup is not None:
            case.setup(ctx)
        outcome = _run(case, ctx)
        if case.check is not None and not outcome.hung:
            try:
                outcome.lost = case.check(ctx, outcome)
            except Exception as exc:  # a file the check expected is missing or damaged
                outcome.lost = f"{type(exc).__name__}: {exc}"[:160]
    finally:
        stop = ctx.notes.get("stop")
        if isinstance(stop, threading.Event):
            stop.set()  # a setup's stream thread
        thread = ctx.notes.get("thread")
        if isinstance(thread, threading.Thread):
            # ...ends, and with it the outlet it pushes to: no stream outlives its row
            thread.join(10)
        for subject in ctx.subjects:
            # an error of the source's own workers is the harness's, not the command's
            with contextlib.suppress(Exception):
                subject.stop()
        for proc in ctx.background:
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(5)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
    _judge(case, ctx, outcome)
    return outcome


def _run(case: Fault, ctx: Context) -> Outcome:
    argv = [a.format(**ctx.values()) for a in case.argv]
    limit, umask = case.fsize, case.umask

    def preexec() -> None:
        if limit is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
        if umask is not None:
            os.umask(umask)

    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "app.cli", *argv],
        env={**ctx.env, **case.env},
        cwd=ctx.tmp,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=preexec,
    )
    ctx.proc = proc
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    stop_seconds = None
    hung = False
    try:
        if case.signal is not None:
            pattern = re.compile(case.ready) if case.ready else None
            deadline = time.monotonic() + case.timeout
            while time.monotonic() < deadline and proc.poll() is None:
                if pattern is None or any(pattern.search(ln) for ln in list(lines)):
                    break
                time.sleep(0.05)
            while (
                case.until is not None
                and not case.until(ctx)
                and time.monotonic() < deadline
                and proc.poll() is None
            ):
                time.sleep(0.05)
            time.sleep(case.after)
            if proc.poll() is None:
                with contextlib.suppress(psutil.Error):
                    kids = psutil.Process(proc.pid).children(recursive=True)
                    ctx.children = {k.pid for k in kids}
                ts = time.monotonic()
                proc.send_signal(case.signal)
                try:
                    proc.wait(case.stop_within + 3.0)
                    stop_seconds = time.monotonic() - ts
                except subprocess.TimeoutExpired:
                    hung = True
        if not hung:
            try:
                proc.wait(max(1.0, case.timeout - (time.monotonic() - t0)))
            except subprocess.TimeoutExpired:
                hung = True
    finally:
        if proc.poll() is None:
            _kill_tree(proc)
        reader.join(5)
        proc.stderr.close()
    return Outcome(
        returncode=None if hung else proc.returncode,
        seconds=time.monotonic() - t0,
        stderr="".join(lines),
        stop_seconds=stop_seconds,
        hung=hung,
    )


def _kill_tree(proc: subprocess.Popen) -> None:
    with contextlib.suppress(psutil.Error):
        for kid in psutil.Process(proc.pid).children(recursive=True):
            kid.kill()
    proc.kill()
    proc.wait()


def _judge(case: Fault, ctx: Context, out: Outcome) -> None:
    if out.hung:
        out.problems.append("hang")
        return
    if out.traceback:
        out.problems.append("traceback")
    if out.returncode != case.exit:
        out.problems.append(f"exit {out.returncode} (expected {case.exit})")
    if case.line and not re.search(case.line, out.last_line):
        out.problems.append(f"message: {out.last_line[:90]!r}")
    if not case.line and case.signal is not None and case.exit == 128 + case.signal:
        # stopped by the row's signal: the last line says so (also when the stop was forced)
        said = rf"^errp-irl \S+: stopped by {signal.Signals(case.signal).name}\b"
        if not re.search(said, out.last_line):
            out.problems.append(f"message: {out.last_line[:90]!r}")
    if out.stop_seconds is not None and out.stop_seconds > case.stop_within:
        out.problems.append(f"stopped in {out.stop_seconds:.1f} s")
    orphans = [p for p in ctx.children if psutil.pid_exists(p) and _alive(p)]
    if orphans:
        out.problems.append(f"{len(orphans)} orphaned child processes")
        for pid in orphans:
            with contextlib.suppress(psutil.Error):
                psutil.Process(pid).kill()
    if out.lost:
        out.problems.append(f"lost: {out.lost}")


def _alive(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.Error:
        return False


SIGINT, SIGTERM = signal.SIGINT, signal.SIGTERM
