"""The fork server a population sweep's workers start from (imports nothing heavy itself).

A sweep worker needs torch, TorchRL and the trainer imported before it can build a run:
~4-5 s of imports on this project's 2-core machine. Spawned, every worker pays them after the
launcher has planned the jobs. A fork server imports ``WORKER_MODULES`` once and every worker
forks from it ready to build. ``python -m infodist.train -m hydra/launcher=population ...``
starts it first thing, so it imports on one core while the launcher (which imports no torch
itself: ``infodist.launcher``) composes and plans the jobs on the other; otherwise the
launcher starts it before planning. The server is a fresh process that
only imported modules, so a worker inherits no thread, RNG or logging state of the
launcher's, as with spawn.
"""

from __future__ import annotations

from collections.abc import Sequence
from multiprocessing import forkserver, get_all_start_methods, get_context
from multiprocessing.context import BaseContext

#: What a sweep worker imports before it can build a trainer (the fork server's preload).
WORKER_MODULES = ("infodist.loop.population", "infodist.loop.trainer", "infodist.train")

POPULATION_LAUNCHER = "hydra/launcher=population"


def population_sweep(argv: Sequence[str]) -> bool:
    """Whether a command line is a multirun through the population launcher."""
    return any(a in ("-m", "--multirun") for a in argv) and POPULATION_LAUNCHER in argv


def start_worker_server() -> BaseContext:
    """The sweep workers' start method: the fork server (started now, its preload set) where
    the platform has one, else spawn (Windows). Starting it again is a no-op."""
    if "forkserver" not in get_all_start_methods():
        return get_context("spawn")
    context = get_context("forkserver")
    context.set_forkserver_preload(list(WORKER_MODULES))
    forkserver.ensure_running()
    return context
