"""Where the seeded runs of a study execute: this machine's process pool or a Dask cluster.

``fgddf montecarlo`` and ``fgddf losssweep`` hand their tasks (one per seed) to :func:`run_tasks`.
Without a scheduler address the runs go to a local ``multiprocessing`` pool (as before); with one
they go to a Dask ``distributed`` cluster (``dask-scheduler`` and ``dask-worker`` processes, any
number of machines). Every task carries its seed, and each run seeds its random generators from
(seed, run) only, so a run's result does not depend on where it ran: the study's summary is the
local one. A worker that dies mid-study costs its tasks a re-run on another worker (the
scheduler reschedules them), a task that raises is retried ``retries`` times, and results are
returned in task order.
"""
import multiprocessing
import os
import tempfile
import hashlib

from ..analysis.report import progress
from ..engine.errors import FgddfError

#: how often a task that raised is re-run before the study fails (distributed's ``retries=``)
RETRIES = 3
#: seconds to wait for the scheduler to answer
CONNECT_TIMEOUT = 30


class ClusterError(FgddfError, ValueError):
    """The ``--scheduler`` cluster cannot run the study (the message names the option)."""


def run_tasks(func, tasks, jobs=1, scheduler=None, desc="runs", retries=RETRIES):
    """``[func(t) for t in tasks]``, on ``jobs`` local processes or on the cluster at ``scheduler``.

    Parameters
    ----------
    func : callable
        A module-level function (workers import it by name).
    tasks : list
        Its arguments, one per run; picklable.
    jobs : int
        Local worker processes (1: this process); ignored with ``scheduler``.
    scheduler : str or None
        Address of a Dask scheduler (``tcp://host:8786`` or ``host:8786``); None: local.
    desc : str
        Label of the progress bar.
    retries : int
        With ``scheduler``: re-runs of a task that raised.

    Returns
    -------
    list
        The results, in the order of ``tasks``.

    Raises
    ------
    ClusterError
        ``distributed`` is not installed, or the scheduler does not answer.
    """
    if scheduler is None:
        if jobs == 1:
            return [func(t) for t in progress(tasks, len(tasks), desc)]
        with multiprocessing.get_context("fork").Pool(jobs) as pool:
            return list(progress(pool.imap(func, tasks), len(tasks), desc))
    try:
        from distributed import Client, as_completed
    except ImportError as e:
        raise ClusterError("--scheduler: needs Dask distributed (Debian: python3-distributed; PyPI: "
                           "distributed), which does not import here: %s" % e)
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except (OSError, ValueError) as e:   # TimeoutError is an OSError
        raise ClusterError("--scheduler: no Dask scheduler answers at %r within %d s: %s"
                           % (scheduler, CONNECT_TIMEOUT, e))
    try:
        threads = {w: n for w, n in client.run(blas_threads).items() if n is not None and n > 1}
        if threads:
            raise ClusterError("--scheduler: workers %s run %s BLAS threads each; start dask-worker with "
                               "OPENBLAS_NUM_THREADS=1 (as the local pool runs), else results differ from the "
                               "local run's in the last bits" % (", ".join(sorted(threads)),
                                                                 "/".join(str(n) for n in sorted(set(threads.values())))))
        futures = client.map(func, tasks, retries=retries, pure=False)
        for _ in progress(as_completed(futures, loop=client.loop), len(futures), desc):
            pass
        return client.gather(futures)
    finally:
        client.close()


def blas_threads():
    """Threads of the OpenBLAS that this process's numpy loaded, or None where it cannot be seen
    (another BLAS, no ``/proc``)."""
    import ctypes
    import numpy  # noqa: F401  (loads its BLAS)
    try:
        with open("/proc/self/maps") as f:
            libs = {line.split()[-1] for line in f if "openblas" in line.lower() and line.rstrip().endswith(".so")
                    or ".so." in line and "openblas" in line.lower()}
    except OSError:
        return None
    for lib in sorted(libs):
        try:
            dll = ctypes.CDLL(lib)
        except OSError:
            continue
        for name in ("openblas_get_num_threads", "openblas_get_num_threads64_", "scipy_openblas_get_num_threads"):
            fn = getattr(dll, name, None)
            if fn is not None:
                return int(fn())
    return None


def cluster_workers(scheduler):
    """Number of worker threads the cluster at ``scheduler`` has now (for the study's timing record)."""
    from distributed import Client
    client = Client(scheduler, timeout=CONNECT_TIMEOUT, set_as_default=False)
    try:
        return sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values())
    finally:
        client.close()


def scenario_source(path):
    """``(absolute path, YAML text)`` of a scenario file, for tasks that may run on another machine."""
    path = os.path.abspath(path)
    with open(path) as f:
        return path, f.read()


def scenario_file(source):
    """A path with the scenario of :func:`scenario_source` on this machine.

    The original path when it holds the same text, else a file in the temporary directory named
    by the text's digest (written once)."""
    path, text = source
    try:
        with open(path) as f:
            if f.read() == text:
                return path
    except OSError:
        pass
    digest = hashlib.sha1(text.encode("utf-8")).hexdigest()[:16]
    local = os.path.join(tempfile.gettempdir(), "fgddf-scenario-%s-%s" % (digest, os.path.basename(path)))
    if not os.path.exists(local):
        tmp = "%s.%d" % (local, os.getpid())
        with open(tmp, "w") as f:
            f.write(text)
        os.replace(tmp, local)
    return local
