"""Start and stop ROS processes (roscore, roslaunch) for the demo and the tests.

Every process runs in its own session on a free loopback port, and :meth:`Managed.stop`
takes the whole process group down (SIGINT, then SIGTERM, then SIGKILL), so nothing
outlives the demo or a test. No rospy here: only subprocesses.
"""
import glob
import os
import re
import signal
import socket
import subprocess
import time
import xmlrpc.client

from .. import ROOT
from ..engine.errors import FgddfError

DEVEL_SETUP = os.path.join(ROOT, "catkin_ws", "devel", "setup.bash")


def free_port():
    """A TCP port that is free on 127.0.0.1 right now."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def workspace_env():
    """The environment after ``source catkin_ws/devel/setup.bash`` (the workspace must be built)."""
    if not os.path.exists(DEVEL_SETUP):
        raise RuntimeError("catkin workspace not built: %s is missing (run `make build`)" % DEVEL_SETUP)
    out = subprocess.run(["bash", "-c", "source %s >/dev/null 2>&1 && env -0" % DEVEL_SETUP],
                         capture_output=True, check=True, timeout=60).stdout
    env = dict(kv.split("=", 1) for kv in out.decode().split("\0") if "=" in kv)
    # /usr/bin first: ROS tools (and scripts starting `#!/usr/bin/env python3`) must run on
    # Debian's /usr/bin/python3, which has rospy, not on a pyenv or venv python3.
    env["PATH"] = "/usr/bin:" + env.get("PATH", "")
    return env


def ros_env(port, ros_home):
    """Workspace environment pointed at a private master on ``127.0.0.1:port``."""
    env = workspace_env()
    env.update({"ROS_MASTER_URI": "http://127.0.0.1:%d" % port, "ROS_IP": "127.0.0.1",
                "ROS_HOME": ros_home, "ROS_LOG_DIR": os.path.join(ros_home, "log"), "PYTHONUNBUFFERED": "1"})
    env.pop("ROS_HOSTNAME", None)
    os.makedirs(ros_home, exist_ok=True)
    return env


class NodeDied(FgddfError, RuntimeError):
    """A process or a node that a command started ended while the command needed it (the
    message names it and quotes its last error lines)."""


#: roslaunch's line for a node that exited with an error (its colour codes aside)
_DIED = re.compile(r"\[(?P<name>[^\[\]\s]+)-\d+\] process has died \[pid \d+, exit code (?P<code>-?\d+), [^\n]*\n"
                   r"log file: (?P<log>[^\s\x1b]+)")
#: the lines of a rospy log file that say why a node stopped
_ERROR_LINE = re.compile(r"\[(ERROR|CRITICAL|FATAL)\]|Traceback|Error:")


def last_error_lines(log_glob, n=6):
    """The last ``n`` error lines of a node's log files (``log_glob``: roslaunch's ``log file:``
    pattern, ``DIR/NAME-N*.log``); without error lines its last ``n`` lines of output."""
    lines = []
    for path in sorted(glob.glob(log_glob)):
        with open(path, "rb") as f:
            lines += f.read().decode(errors="replace").splitlines()
    errors = [ln for ln in lines if _ERROR_LINE.search(ln)]
    return (errors or [ln for ln in lines if ln.strip()])[-n:]


class Managed:
    """A subprocess in its own session whose whole group is stopped on :meth:`stop`."""

    def __init__(self, cmd, env, log_path, cwd=None):
        self.cmd = cmd
        self.log_path = log_path
        self.log = open(log_path, "wb")
        self.proc = subprocess.Popen(cmd, env=env, stdout=self.log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True, cwd=cwd)

    def alive(self):
        return self.proc.poll() is None

    def stop(self, timeout=20.0):
        """SIGINT the process group, wait, then escalate; returns the exit code."""
        if self.proc.poll() is not None and self._group_alive():
            try:   # the leader is gone but its children are not: they still get their SIGINT
                os.killpg(self.proc.pid, signal.SIGINT)
            except (ProcessLookupError, PermissionError):
                pass
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
            if self.proc.poll() is not None:
                break
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        # children that outlived the leader (rosbag's wrapper exits before its recorder has
        # closed the bag): a few seconds to finish, then SIGKILL
        t_end = time.time() + 5.0
        while time.time() < t_end and self._group_alive():
            time.sleep(0.05)
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        self.log.close()
        return self.proc.returncode

    def _group_alive(self):
        try:
            os.killpg(self.proc.pid, 0)
            return True
        except (ProcessLookupError, PermissionError):
            return False

    def output(self):
        with open(self.log_path, "rb") as f:
            return f.read().decode(errors="replace")

    def died(self):
        """The nodes this roslaunch reported dead: ``[(name, exit code, log glob)]``."""
        return [("/" + m.group("name"), int(m.group("code")), m.group("log")) for m in _DIED.finditer(self.output())]

    def check(self, what=None):
        """Raise :class:`NodeDied` if this process ended or (a roslaunch) reported a node dead:
        the message names the node and quotes its last error lines."""
        what = what or os.path.basename(self.cmd[0])
        dead = self.died()
        if dead:
            name, code, log = dead[0]
            lines = last_error_lines(log)
            raise NodeDied("node %s (started by %s) died with exit code %d%s%s\n  %s\n(its log: %s; %s's output: %s)"
                           % (name, what, code, "" if len(dead) == 1 else
                              ", and %d more: %s" % (len(dead) - 1, ", ".join(d[0] for d in dead[1:])),
                              "; its last error lines:" if lines else "", "\n  ".join(lines) or "(no output)",
                              log, what, self.log_path))
        if not self.alive():
            tail = [ln for ln in self.output().splitlines() if ln.strip()][-6:]
            raise NodeDied("%s exited early with code %s; its last lines:\n  %s\n(its output: %s)"
                           % (what, self.proc.returncode, "\n  ".join(tail) or "(no output)", self.log_path))


def wait_for_master(uri, timeout=30.0):
    """Block until the ROS master at ``uri`` answers (bounded by ``timeout``)."""
    t_end = time.time() + timeout
    while time.time() < t_end:
        try:
            code, _, _ = xmlrpc.client.ServerProxy(uri).getSystemState("/fgddf_wait")
            if code == 1:
                return True
        except (OSError, xmlrpc.client.Error):
            pass
        time.sleep(0.1)
    raise RuntimeError("ROS master at %s did not come up within %.0f s" % (uri, timeout))


def start_roscore(port, env, log_dir):
    """``roscore -p port`` (its own session), waited for."""
    m = Managed(["roscore", "-p", str(port)], env, os.path.join(log_dir, "roscore.log"))
    try:
        wait_for_master(env["ROS_MASTER_URI"])
    except RuntimeError:
        m.stop()
        raise
    return m


def roslaunch(launch_file, args, env, log_path):
    """``roslaunch FILE key:=value ...`` by the file's path (generated launch files are not in the package)."""
    cmd = ["roslaunch", "--wait", launch_file] + ["%s:=%s" % kv for kv in args.items()]
    return Managed(cmd, env, log_path)
