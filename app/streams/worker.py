"""One worker thread that repeats a step until stopped and hands its error to the caller.

Every background job of the live side (an acquisition inlet, the recorder's writer and
opener, the synthetic subject's pacer and moves listener, the player) is a :class:`Worker`:
one place decides how a thread is started, stopped and how its death is reported (mne-lsl's
issue tracker shows what a silently dead acquisition thread costs).
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from app.errors import UserError


class Worker:
    """Run ``step()`` in a daemon thread until :meth:`stop` (or until it returns ``False``).

    Parameters
    ----------
    name : str
        Thread name, also used in error messages.
    step : callable
        One unit of work; it should block for at most a few tens of milliseconds (a pull
        with a timeout) so :meth:`stop` is prompt. Returning ``False`` ends the worker.
    on_error : callable, optional
        Called in the worker thread with the exception that ended it (set a status...).
    on_exit : callable, optional
        Called in the worker thread when the loop ends, error or not (flush, close).
    """

    def __init__(
        self,
        name: str,
        step: Callable[[], bool | None],
        *,
        on_error: Callable[[BaseException], None] | None = None,
        on_exit: Callable[[], None] | None = None,
    ) -> None:
        self.name = name
        self._step = step
        self._on_error = on_error
        self._on_exit = on_exit
        self.stopping = threading.Event()
        self.error: BaseException | None = None
        self._thread: threading.Thread | None = None

    def start(self) -> Worker:
        """Start the thread (once)."""
        if self._thread is not None:
            raise RuntimeError(f"{self.name} is already running")
        self.stopping.clear()
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            while not self.stopping.is_set():
                if self._step() is False:
                    break
        except BaseException as exc:  # kept for the caller: no silent thread death
            self.error = exc
            if self._on_error is not None:
                self._on_error(exc)
        finally:
            if self._on_exit is not None:
                try:
                    self._on_exit()
                except BaseException as exc:
                    self.error = self.error or exc

    def stop(self, timeout: float = 5.0) -> None:
        """Ask the loop to end and wait for it (at most ``timeout`` seconds)."""
        self.stopping.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    @property
    def alive(self) -> bool:
        """Whether the thread is running."""
        return self._thread is not None and self._thread.is_alive()

    def check(self) -> None:
        """Re-raise in the caller the exception that ended the worker, if any.

        A :class:`~app.errors.UserError` (bad input met in the worker: a stream that came
        back with another shape) is re-raised as such, so the command line shows its one
        line; anything else is wrapped, naming the worker.
        """
        err = self.error
        if err is None:
            return
        if isinstance(err, UserError):
            raise UserError(f"{self.name}: {err}") from err
        raise RuntimeError(f"{self.name} failed: {err!r}") from err
