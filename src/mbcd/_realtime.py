"""Real-time scheduling of the calling thread (Linux SCHED_FIFO) for the live paths:
``mbcd serve`` (the virtual robot) and ``mbcd monitor --rtde`` (the reader). A thread under
SCHED_FIFO is no longer held up for other processes' time slices (a 4 ms slice is two samples
at 500 Hz); threads it starts later inherit the policy."""
from __future__ import annotations

import os
from typing import Callable, Optional

#: real-time priorities tried by default (``--rt-priority`` not given): the monitor above the
#: virtual robot, so that the reader is never preempted by the server it reads
DEFAULT_RT_PRIORITY = {"serve": 10, "monitor": 11}


def apply_realtime(priority: Optional[int], default: int, note: Callable[[str], None]):
    """The ``--rt-priority`` rule of ``mbcd serve`` and ``mbcd monitor`` for the calling thread
    (and the threads it starts later): None tries SCHED_FIFO at ``default`` and, if the OS
    does not permit it, goes on under the normal scheduler with one ``note``; 0 keeps the
    normal scheduler; 1-99 is required (InputError if not permitted). Returns a function that
    restores the previous policy (call it after the run)."""
    if priority == 0 or not hasattr(os, "sched_getscheduler"):
        return lambda: None
    before = os.sched_getscheduler(0), os.sched_getparam(0)

    def restore() -> None:
        try:
            os.sched_setscheduler(0, *before)
        except OSError:
            pass

    if priority is not None:
        set_realtime(priority)
        return restore
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(default)))
    except PermissionError:
        note(f"the normal scheduler: SCHED_FIFO {default} is not permitted here (root or an rtprio limit needed), "
             "so samples may drop under load; --rt-priority 0 silences this")
        return lambda: None
    note(f"SCHED_FIFO priority {default} (--rt-priority 0: the normal scheduler)")
    return restore


def set_realtime(priority: int) -> None:
    """Run the calling thread (and the threads it starts later) under SCHED_FIFO at ``priority``
    (1-99): the OS then no longer holds it up for other processes' time slices (a 4 ms slice
    is two samples at 500 Hz). Needs CAP_SYS_NICE (root, or an rtprio limit)."""
    from .errors import InputError

    if not (hasattr(os, "sched_setscheduler") and 1 <= int(priority) <= 99):
        raise InputError(f"real-time priority {priority!r}; expected 1..99 on Linux")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except PermissionError:
        raise InputError(f"cannot set real-time priority {priority} (SCHED_FIFO): not permitted; expected root "
                         "or an rtprio limit (ulimit -r), or leave out --rt-priority") from None
