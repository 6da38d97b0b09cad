"""Preemption: a run told to stop (SIGUSR2 or SIGTERM) checkpoints at the next batch
boundary and stops with `Preempted`, so a requeued job resumes bit-exactly.

On Slurm, submitit asks for a signal `signal_delay_s` before the time limit (SIGUSR2
unless $SUBMITIT_PREEMPT_SIGNAL names another) and installs a handler for it that
resubmits the job (hydra-submitit-launcher's `checkpoint()`), requeues it and exits at
once, mid-batch. `PreemptionGuard` replaces that handler, and SIGTERM's, for the
duration of `train()`: the signal only sets a flag; the trainer checks it after each
batch, saves its checkpoint (evaluation and training rows included) and calls
`stop()`, which restores the previous handlers and hands them the signal (submitit
then requeues and exits), then raises `Preempted` if the previous handler returned or
there was none. A signal that arrives after the last check, once the run has finished,
is re-raised on exit with the previous handlers in place, so it is never lost.

Waiting for a boundary can take long: a huge config spends minutes building its envs,
in its first evaluation or in one batch. So the trainer also checks the flag between
the phases that build a cell, and a second signal stops the run at once (`Preempted`
raised from the handler, no checkpoint: the rerun resumes from the last one, exactly).
"""

from __future__ import annotations

import os
import signal
import threading
from types import FrameType
from typing import Any


class Preempted(RuntimeError):
    """The run was asked to stop (preemption or time limit); its checkpoint is saved and
    running the same command again resumes it. Not a failure of the run."""


def preemption_signals() -> tuple[signal.Signals, ...]:
    """SIGTERM and submitit's preemption signal ($SUBMITIT_PREEMPT_SIGNAL, default USR2)."""
    name = os.environ.get("SUBMITIT_PREEMPT_SIGNAL")
    usr = getattr(signal, f"SIG{name or 'USR2'}", None)
    if not isinstance(usr, signal.Signals):
        if name:  # asked for by name: a typo must not silently disable preemption
            raise ValueError(f"SUBMITIT_PREEMPT_SIGNAL={name!r} names no signal (e.g. USR2)")
        return (signal.SIGTERM,)  # a platform without SIGUSR2 (Windows)
    return tuple(dict.fromkeys((signal.SIGTERM, usr)))


class PreemptionGuard:
    """`with PreemptionGuard() as guard:` installs the flag-setting handlers; on exit the
    previous handlers come back, whatever happened inside.

    Handlers can only be installed from the main thread; elsewhere (e.g. a threaded
    launcher) the guard does nothing and `requested` stays False. A signal the process
    ignores (SIG_IGN) stays ignored.
    """

    def __init__(self, signals: tuple[signal.Signals, ...] | None = None):
        self.signals = preemption_signals() if signals is None else signals
        self.previous: dict[signal.Signals, Any] = {}
        self.received: signal.Signals | None = None

    @property
    def requested(self) -> bool:
        return self.received is not None

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        # The first signal is only a flag: the trainer acts at a batch boundary, where its
        # state is consistent. A second one means "now" (a batch of a huge config can take
        # minutes): stopping mid-batch loses only what the last checkpoint does not hold,
        # and resuming from that checkpoint is as exact as after a kill.
        if self.received is None:
            self.received = signal.Signals(signum)
            return
        self.received = signal.Signals(signum)
        self.stop(
            "a second signal stops at once, without a checkpoint; rerun to resume from the last one"
        )

    def __enter__(self) -> PreemptionGuard:
        if threading.current_thread() is threading.main_thread():
            for sig in self.signals:
                if signal.getsignal(sig) is not signal.SIG_IGN:
                    self.previous[sig] = signal.signal(sig, self._handle)
        return self

    def restore(self) -> None:
        for sig, handler in self.previous.items():
            # None: installed outside Python; the default is the closest we can restore.
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)
        self.previous = {}

    def __exit__(self, exc_type, exc, traceback) -> None:
        installed = bool(self.previous)
        self.restore()
        if installed and exc_type is None and self.received is not None:
            signal.raise_signal(self.received)  # arrived after the last batch boundary

    def stop(self, message: str) -> None:
        """Restore the previous handlers, pass them the signal, raise `Preempted`."""
        received, previous = self.received, self.previous.get(self.received)
        self.received = None  # handled here: __exit__ must not raise it again
        self.restore()
        name = received.name if received is not None else "a stop request"
        if callable(previous):
            previous(int(received), None)  # submitit: requeue the job, then sys.exit
        raise Preempted(f"{name} received: {message}")
