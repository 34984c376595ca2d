"""Run ``pibb-tl`` (or ``pibb_tl.training``) in a child process and SIGKILL it at a chosen point.

Used by ``tests/test_faults.py``::

    python fault_runner.py MODE N REPORT -- ARGV...

MODE says where the N-th event kills the process with ``SIGKILL`` (no
handler, no cleanup, as ``kill -9`` from outside):

``none``
    no kill; REPORT gets a JSON record of the events seen (cost-function
    calls, ``os.replace`` calls, the cost-call count at the start of each
    restart), from which the tests draw kill points;
``cost``
    at the N-th call of a training cost function (inside an update);
``replace``
    at the N-th ``os.replace``: a checkpoint, ``run.json``, ``theta.npy`` or
    ``result.json`` is fully written to its temporary file and not yet moved
    into place;
``pause``
    no kill: at the N-th cost call the child creates ``REPORT.paused`` and
    waits (at most two minutes) until ``REPORT.go`` exists, so that a test
    can act while the command is half-way through its run (a second writer
    into the same folder).

ARGV is a ``pibb-tl`` command line, or ``lib JSON`` for
``pibb_tl.training.train(**JSON)`` followed by ``save_result`` (to pass
settings the command line has no option for, such as ``extra_restarts``).
Only this child process is patched; the code under test is the installed one.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time


def main() -> int:
    mode, n, report = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    argv = sys.argv[sys.argv.index("--") + 1:]
    events = {"cost": 0, "replace": 0, "restart_starts": []}

    def event(kind: str) -> None:
        events[kind] += 1
        if mode == "pause" and kind == "cost" and events[kind] == n:
            open(report + ".paused", "w").close()
            deadline = time.monotonic() + 120.0
            while not os.path.exists(report + ".go") and time.monotonic() < deadline:
                time.sleep(0.02)
        elif kind == mode and events[kind] == n:
            os.kill(os.getpid(), signal.SIGKILL)

    import pibb_tl.training._train as training

    make = training.make_cost_function

    class Counted:
        def __init__(self, fn):
            self.fn = fn

        def __call__(self, thetas):
            event("cost")
            return self.fn(thetas)

        def close(self):
            self.fn.close()

    training.make_cost_function = lambda *a, **k: Counted(make(*a, **k))
    run_restart = training._run_restart

    def counted_restart(*a, **k):
        events["restart_starts"].append(events["cost"])
        return run_restart(*a, **k)

    training._run_restart = counted_restart
    replace = os.replace

    def counted_replace(src, dst, *a, **k):
        event("replace")
        return replace(src, dst, *a, **k)

    os.replace = counted_replace
    if argv[0] == "lib":
        kwargs = json.loads(argv[1])
        result = training.train(**kwargs)
        from pibb_tl.training import save_result

        save_result(result, kwargs["out_dir"])
        code = 0 if result.satisfied else 1
    else:
        from pibb_tl.cli import main as cli_main

        code = cli_main(argv)
    with open(report, "w") as fh:
        json.dump(events, fh)
    return code


if __name__ == "__main__":
    sys.exit(main())
