"""Share independent jobs out round-robin between this process and forked copies of it.

`RoundRobin(work, count, workers)` runs ``work(0) … work(count − 1)`` and yields their results in
that order. With ``workers = w > 1`` it forks ``w − 1`` copies of the process; copy ``i`` runs the
jobs ``k ≡ i (mod w)`` and this process the jobs ``k ≡ 0``. A copy inherits everything by the fork
(for the planner: the mesh, its BVH and ray scene, the candidates, the noise), so nothing is sent
to it, and each result comes back pickled over a pipe. A job's result must therefore not depend
on which process ran it (the planner's chunks depend only on their own inputs).

Forking is used only where it is safe: on POSIX, from a process running no other thread (a fork
copies only the calling thread, so a lock another thread held would stay held in the copy), and
never from within a copy. Elsewhere, and for one worker, the jobs simply run here in order. A copy
that fails or dies leaves its remaining jobs to this process, which then raises the job's own
error if there is one. Leaving the context early (an error, a cancelled plan) kills the copies.
"""

from __future__ import annotations

import contextlib
import logging
import os
import pickle
import signal
import threading
from collections.abc import Callable, Iterator
from typing import Any, BinaryIO

log = logging.getLogger(__name__)

#: True inside a forked copy: it never forks again.
_IN_COPY = False


def can_fork() -> bool:
    """Whether `RoundRobin` may fork here (POSIX, no other thread, not inside a copy)."""
    return hasattr(os, "fork") and not _IN_COPY and threading.active_count() == 1


class RoundRobin:
    """Context manager yielding ``work(k)`` for k in range(count), shared over `workers` processes.

    Attributes
    ----------
    workers : int
        Processes actually used (1 where forking is not possible).
    """

    def __init__(self, work: Callable[[int], Any], count: int, workers: int) -> None:
        self._work = work
        self._count = count
        self.workers = max(1, min(int(workers), count))
        if self.workers > 1 and not can_fork():
            log.debug("not forking (threads running or not POSIX): %d jobs in this process", count)
            self.workers = 1
        self._copies: dict[int, tuple[int, BinaryIO | None]] = {}  # index -> (pid, pipe)

    def __enter__(self) -> Iterator[Any]:
        for index in range(1, self.workers):
            self._copies[index] = self._fork(index)
        return self._results()

    def __exit__(self, *exc_info: object) -> None:
        for pid, pipe in self._copies.values():
            if pipe is not None:
                pipe.close()
            if exc_info[0] is not None:
                _kill(pid)
            _reap(pid)
        self._copies.clear()

    def _fork(self, index: int) -> tuple[int, BinaryIO]:
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the copy: run its share, send each result, never return
            os.close(read)
            _run_copy(self._work, range(index, self._count, self.workers), write)
        os.close(write)
        return pid, os.fdopen(read, "rb")

    def _results(self) -> Iterator[Any]:
        for k in range(self._count):
            owner = k % self.workers
            if owner:
                result = self._receive(owner, k)
                if result is not _MISSING:
                    yield result
                    continue
            yield self._work(k)

    def _receive(self, owner: int, k: int) -> Any:
        """Job k's result from copy `owner`, or _MISSING if that copy failed (its jobs run here)."""
        pid, pipe = self._copies[owner]
        if pipe is None:
            return _MISSING
        try:
            got, result = pickle.load(pipe)
            if got == k:
                return result
            log.warning("forked worker %d sent job %d for %d; running its jobs here", pid, got, k)
        except (EOFError, OSError, pickle.UnpicklingError):
            log.warning("forked worker %d stopped before job %d; running its jobs here", pid, k)
        pipe.close()
        self._copies[owner] = (pid, None)
        return _MISSING


_MISSING = object()


def _run_copy(work: Callable[[int], Any], jobs: range, fd: int) -> None:
    """Body of a forked copy: each job's ``(k, result)`` pickled to `fd`; exits without cleanup."""
    global _IN_COPY
    _IN_COPY = True
    code = 0
    try:
        with os.fdopen(fd, "wb") as out:
            for k in jobs:
                pickle.dump((k, work(k)), out, protocol=pickle.HIGHEST_PROTOCOL)
                out.flush()
    except BaseException:  # the parent runs the job again and raises its error there
        code = 1
    finally:
        os._exit(code)  # no atexit handlers, no flushing of the parent's buffers


def _kill(pid: int) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGKILL)


def _reap(pid: int) -> None:
    with contextlib.suppress(ChildProcessError):
        os.waitpid(pid, 0)
