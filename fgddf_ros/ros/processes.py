"""Start and stop ROS processes (roscore, roslaunch) for the demo and the tests.

Every process runs in its own session on a free loopback port, and :meth:`Managed.stop`
takes the whole process group down (SIGINT, then SIGTERM, then SIGKILL), so nothing
outlives the demo or a test. No rospy here: only subprocesses.
"""
import os
import signal
import socket
import subprocess
import time
import xmlrpc.client

from .. import ROOT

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


class Managed:
    """A subprocess in its own session whose whole group is stopped on :meth:`stop`."""

    def __init__(self, cmd, env, log_path):
        self.cmd = cmd
        self.log_path = log_path
        self.log = open(log_path, "wb")
        self.proc = subprocess.Popen(cmd, env=env, stdout=self.log, stderr=subprocess.STDOUT,
                                     start_new_session=True)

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
    """``roslaunch FILE key:=value ...`` by absolute path (see README: package-relative lookup)."""
    cmd = ["roslaunch", "--wait", launch_file] + ["%s:=%s" % kv for kv in args.items()]
    return Managed(cmd, env, log_path)
