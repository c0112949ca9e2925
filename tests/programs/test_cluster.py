"""``--scheduler``: studies on a real Dask cluster (a dask-scheduler and two dask-worker processes on
loopback) give the local run's summary.json, also when a worker is killed mid-study."""
import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from conftest import CONFIG, ROOT, wait_until

distributed = pytest.importorskip("distributed", reason="Dask distributed is not installed in this Python")

CFG = os.path.join(CONFIG, "hardware_2r5t.yaml")
MC = ["--runs", "8", "--steps", "60", "--seed", "3", "--success-prob", "1.0,0.5",
      "--rules", "centralized,hs_cf,hs_ci"]
LS = ["--runs", "3", "--steps", "40", "--seed", "5", "--success-prob", "0.3,1.0", "--ack-loss", "0,0.2"]


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env():
    return dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""),
                OPENBLAS_NUM_THREADS="1")


def _stop(p):
    if p.poll() is None:
        p.kill()
    try:
        p.wait(timeout=10)
    except subprocess.TimeoutExpired:  # pragma: no cover
        pass


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """``(address, {name: worker process}, client)`` of a scheduler and two one-thread workers."""
    logs = tmp_path_factory.mktemp("dask")
    port = free_port()
    address = "tcp://127.0.0.1:%d" % port
    procs = []
    client = None

    def spawn(name, args):
        log = open(str(logs / (name + ".log")), "w")
        p = subprocess.Popen([sys.executable, "-m"] + args, env=_env(), cwd=str(logs), stdout=log,
                             stderr=subprocess.STDOUT)
        log.close()
        procs.append(p)
        return p

    try:
        spawn("scheduler", ["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port),
                            "--no-dashboard"])
        workers = {n: spawn(n, ["distributed.cli.dask_worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                                "--no-nanny", "--no-dashboard", "--name", n, "--death-timeout", "60"])
                   for n in ("w1", "w2")}
        client = distributed.Client(address, timeout=60, set_as_default=False)
        wait_until(lambda: len(client.scheduler_info()["workers"]) == 2, 90, "two dask workers")
        yield address, workers, client
    finally:
        if client is not None:
            client.close()
        for p in reversed(procs):
            _stop(p)


def fgddf(args, **kw):
    """``fgddf ARGS`` as a user runs it: a process, one BLAS thread (the cli's default)."""
    return subprocess.run([sys.executable, "-m", "fgddf_ros.programs.cli"] + args, env=_env(), cwd=ROOT,
                          stdout=subprocess.DEVNULL, timeout=300, **kw).returncode


def local(tmp_path, cmd, args, name):
    out = tmp_path / ("local_" + name)
    assert fgddf([cmd, CFG] + args + ["--jobs", "1", "--out", str(out)]) == 0
    return out


def test_losssweep_on_the_cluster_equals_the_local_run(cluster, tmp_path):
    address, _, _ = cluster
    ref = local(tmp_path, "losssweep", LS, "ls")
    out = tmp_path / "cluster_ls"
    assert fgddf(["losssweep", CFG] + LS + ["--scheduler", address, "--out", str(out)]) == 0
    assert (out / "losssweep.json").read_bytes() == (ref / "losssweep.json").read_bytes()


def test_montecarlo_on_the_cluster_equals_the_local_run_when_a_worker_dies(cluster, tmp_path):
    address, workers, client = cluster
    ref = local(tmp_path, "montecarlo", MC, "mc")
    ref_summary = (ref / "summary.json").read_bytes()

    out = tmp_path / "cluster_mc"
    assert fgddf(["montecarlo", CFG] + MC + ["--scheduler", address, "--out", str(out)]) == 0
    assert (out / "summary.json").read_bytes() == ref_summary
    timing = json.loads((out / "timing.json").read_text())
    assert timing["scheduler"] == address and timing["jobs"] == 2

    # the same study again as a user runs it (a process), killing worker w1 while it runs a task
    killed = tmp_path / "killed_mc"
    study = subprocess.Popen([sys.executable, "-m", "fgddf_ros.programs.cli", "montecarlo", CFG] + MC
                             + ["--scheduler", address, "--out", str(killed)], env=_env(), cwd=ROOT,
                             stdout=subprocess.DEVNULL)
    try:
        addr = {i["name"]: a for a, i in client.scheduler_info()["workers"].items()}["w1"]
        wait_until(lambda: client.processing().get(addr) or study.poll() is not None, 120,
                   "a task of the study on worker w1")
        assert study.poll() is None, "the study ended before any task reached w1"
        workers["w1"].send_signal(signal.SIGKILL)
        workers["w1"].wait(timeout=10)
        t_end = time.time() + 300
        while study.poll() is None and time.time() < t_end:
            time.sleep(0.1)
        assert study.poll() == 0, "the study did not complete after the worker died (rc %r)" % study.poll()
    finally:
        _stop(study)
    assert len(client.scheduler_info()["workers"]) == 1
    assert (killed / "summary.json").read_bytes() == ref_summary


def test_an_unreachable_scheduler_is_an_error_naming_the_option(capsys, monkeypatch):
    from fgddf_ros.programs import cluster
    from fgddf_ros.programs.cli import main
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 2)
    port = free_port()   # closed again: nothing listens there
    assert main(["montecarlo", CFG, "--runs", "1", "--steps", "5", "--scheduler", "tcp://127.0.0.1:%d" % port]) == 2
    err = capsys.readouterr().err
    assert "--scheduler" in err and str(port) in err
