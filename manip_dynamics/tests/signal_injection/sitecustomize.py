"""Test instrument: a process sends itself a signal from inside a chosen function (tests only).

Python's site module imports this file at start when its folder is on PYTHONPATH. With
SIGNAL_INSIDE="<path suffix>:<function name>" in the environment, the first call of that
function in the main thread (and, if SIGNAL_AFTER_IMPORT names a module, only once that
module is imported) sends the process SIGNAL_NAME (default SIGINT) and runs on a little, so
that Python runs the signal's handler inside that call, with its callers on the stack: the
moment a signal from outside could arrive, made repeatable. Nothing else is changed.
"""

import os
import signal
import sys
import time


def _install():
    where = os.environ.get("SIGNAL_INSIDE")
    if not where:
        return
    suffix, function = where.rsplit(":", 1)
    after = os.environ.get("SIGNAL_AFTER_IMPORT")
    number = signal.Signals[os.environ.get("SIGNAL_NAME", "SIGINT")]

    def profile(frame, event, arg):
        if event != "call" or frame.f_code.co_name != function \
                or not frame.f_code.co_filename.endswith(suffix) \
                or (after and after not in sys.modules):
            return
        sys.setprofile(None)
        os.write(2, f"[signal_injection] {number.name} inside {where} at "
                    f"{time.monotonic():.6f}\n".encode())  # CLOCK_MONOTONIC: system-wide
        os.kill(os.getpid(), number)
        total = 0
        for i in range(10000):  # Python runs a pending signal's handler between bytecodes
            total += i

    sys.setprofile(profile)


_install()
