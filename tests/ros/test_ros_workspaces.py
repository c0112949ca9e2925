"""The package in ordinary catkin workspaces (docs/ros.md, "Workspaces"), built for real:

a copy of the repository (its files as git lists them) with its own ``catkin_ws/`` built
(``tools/build.sh``) is the package ``src/fgddf_ros`` of throw-away outer workspaces built with
``catkin_make``, ``catkin_make install`` and ``catkin build``. In each, and in the copy's own
workspace, a real roscore on a free loopback port, ``roslaunch fgddf_ros robot.launch`` and
``rosrun fgddf_ros fusion_node`` by package name: both fusion nodes publish their latched settings,
and each runs the node of that workspace (its devel relay, its install space, or the copy's
``nodes/``), not another one found on the way.
"""
import os
import shutil
import subprocess
import xmlrpc.client

import pytest

from fgddf_ros.ros import processes

from conftest import ROOT, require_ros, wait_until

require_ros()

#: what a build may take on a loaded 2-core machine [s]
BUILD_TIMEOUT = 600


def clean_env():
    """This process's environment without any sourced workspace (a fresh shell), ROS tools on
    Debian's python; with /opt/ros/noetic sourced where it exists."""
    env = {k: v for k, v in os.environ.items()
           if not (k.startswith("ROS") or k in ("CMAKE_PREFIX_PATH", "PYTHONPATH", "LD_LIBRARY_PATH",
                                                 "PKG_CONFIG_PATH", "CATKIN_SHELL", "_CATKIN_SETUP_DIR"))}
    env["PATH"] = "/usr/bin:" + env.get("PATH", "")
    if os.path.exists("/opt/ros/noetic/setup.bash"):
        env = sourced("/opt/ros/noetic/setup.bash", env)
    return env


def sourced(setup, base):
    """``base`` after ``source setup``."""
    out = subprocess.run(["bash", "-c", "source %s >/dev/null 2>&1 && env -0" % setup], env=base,
                         capture_output=True, check=True, timeout=60).stdout
    env = dict(kv.split("=", 1) for kv in out.decode().split("\0") if "=" in kv)
    env["PATH"] = "/usr/bin:" + env.get("PATH", "")
    return env


def sh(cmd, cwd, env, log):
    """Run ``cmd`` (a list) in ``cwd``; its output goes to ``log``; AssertionError with the tail if it fails."""
    env = dict(env, PWD=cwd)   # catkin_make takes its base path from $PWD
    with open(log, "wb") as f:
        res = subprocess.run(cmd, cwd=cwd, env=env, stdout=f, stderr=subprocess.STDOUT, timeout=BUILD_TIMEOUT,
                             stdin=subprocess.DEVNULL)
    if res.returncode != 0:
        with open(log, "rb") as f:
            raise AssertionError("%s failed (%d):\n%s" % (" ".join(cmd), res.returncode,
                                                           f.read().decode(errors="replace")[-3000:]))


@pytest.fixture(scope="module")
def copy(tmp_path_factory):
    """A copy of the repository's files (tracked and new, not ignored) in ``make/src/fgddf_ros``,
    with its own workspace built: the clone of a user who also ran ``make build``."""
    base = str(tmp_path_factory.mktemp("workspaces"))
    pkg = os.path.join(base, "make", "src", "fgddf_ros")
    os.makedirs(pkg)
    git = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, capture_output=True,
                         timeout=60)
    if git.returncode == 0:
        files = git.stdout.decode().split("\0")
    else:   # not a git checkout (an unpacked archive): everything but what builds and runs make
        skip = {".git", ".venv", ".venv-noetic", "build", "out", "__pycache__", ".pytest_cache", "bench_results"}
        files = []
        for d, dirs, names in os.walk(ROOT):
            rel_d = os.path.relpath(d, ROOT)
            dirs[:] = [x for x in dirs if x not in skip and not (rel_d == "catkin_ws" and x in ("build", "devel",
                                                                                                   "install"))]
            files += [os.path.normpath(os.path.join(rel_d, n)) for n in names]
    for rel in filter(None, files):
        src = os.path.join(ROOT, rel)
        if not os.path.lexists(src):
            continue   # deleted in the work tree, not yet committed
        dst = os.path.join(pkg, rel)
        os.makedirs(os.path.dirname(dst), exist_ok=True)
        if os.path.islink(src):
            os.symlink(os.readlink(src), dst)
        else:
            shutil.copy2(src, dst)
    sh([os.path.join(pkg, "tools", "build.sh")], pkg, clean_env(), os.path.join(base, "own_build.log"))
    assert os.path.exists(os.path.join(pkg, "catkin_ws", "devel", "setup.bash"))
    return base, pkg


def node_command(uri, name):
    """The command line of node ``name`` (its process, through the master)."""
    code, _, node_uri = xmlrpc.client.ServerProxy(uri).lookupNode("/fgddf_ws_test", name)
    assert code == 1, "%s is not registered" % name
    pid = xmlrpc.client.ServerProxy(node_uri).getPid("/fgddf_ws_test")[2]
    with open("/proc/%d/cmdline" % pid, "rb") as f:
        return [a.decode() for a in f.read().split(b"\0") if a]


def start_one_robot_each_way(setup, pkg, d, node_prefix):
    """With ``setup`` sourced: roscore, ``roslaunch fgddf_ros robot.launch`` (robot1) and ``rosrun
    fgddf_ros fusion_node`` (robot2), by package name; both publish their latched settings, and each
    fusion node is a program below ``node_prefix``."""
    port = processes.free_port()
    env = sourced(setup, clean_env())
    env.update({"ROS_MASTER_URI": "http://127.0.0.1:%d" % port, "ROS_IP": "127.0.0.1", "PYTHONUNBUFFERED": "1",
                "ROS_HOME": os.path.join(d, "ros_home"), "ROS_LOG_DIR": os.path.join(d, "ros_home", "log")})
    env.pop("ROS_HOSTNAME", None)
    os.makedirs(d, exist_ok=True)
    config = os.path.join(pkg, "config", "hardware_2r5t.yaml")
    core = processes.start_roscore(port, env, d)
    started = []
    try:
        started.append(processes.Managed(["roslaunch", "fgddf_ros", "robot.launch", "robot:=robot1",
                                          "config:=" + config], env, os.path.join(d, "roslaunch.log")))
        started.append(processes.Managed(["rosrun", "fgddf_ros", "fusion_node", "__ns:=/robot2", "__name:=fusion",
                                          "_scenario:=" + config, "_robot:=robot2"], env,
                                         os.path.join(d, "rosrun.log")))
        for robot in ("robot1", "robot2"):
            res = subprocess.run(["rostopic", "echo", "-n", "1", "/%s/settings" % robot], env=env, timeout=90,
                                 capture_output=True, text=True, stdin=subprocess.DEVNULL)
            logs = "\n".join(m.output()[-1500:] for m in started)
            assert res.returncode == 0 and "robot: %s" % robot in res.stdout, (res.stdout[-500:], res.stderr, logs)
        for robot in ("robot1", "robot2"):
            cmd = wait_until(lambda: node_command(env["ROS_MASTER_URI"], "/%s/fusion" % robot), 10, "the node")
            script = next(a for a in cmd if a.endswith("fusion_node"))
            assert script.startswith(node_prefix), (robot, cmd, node_prefix)
        for m in started:
            assert m.alive(), m.output()[-2000:]
            assert "multiple files" not in m.output() and "non-unique" not in m.output()
    finally:
        for m in started:
            m.stop()
        core.stop()


def test_the_copy_s_own_workspace_resolves_by_package_name(copy):
    base, pkg = copy
    start_one_robot_each_way(os.path.join(pkg, "catkin_ws", "devel", "setup.bash"), pkg, os.path.join(base, "own"),
                             os.path.join(pkg, "build", ".catkin_src", "fgddf_ros", "nodes"))


def test_an_outer_workspace_built_with_catkin_make_and_its_install_space(copy):
    base, pkg = copy
    ws = os.path.join(base, "make")
    sh(["catkin_make", "-DPYTHON_EXECUTABLE=/usr/bin/python3"], ws, clean_env(), os.path.join(base, "make.log"))
    start_one_robot_each_way(os.path.join(ws, "devel", "setup.bash"), pkg, os.path.join(base, "make_run"),
                             os.path.join(ws, "devel", "lib", "fgddf_ros"))
    sh(["catkin_make", "install", "-DPYTHON_EXECUTABLE=/usr/bin/python3"], ws, clean_env(),
       os.path.join(base, "install.log"))
    for rel in ("lib/fgddf_ros/fusion_node", "share/fgddf_ros/launch/robot.launch",
                "share/fgddf_ros/config/hardware_2r5t.yaml", "lib/python3/dist-packages/fgddf_ros/msg/__init__.py"):
        assert os.path.exists(os.path.join(ws, "install", rel)), rel
    start_one_robot_each_way(os.path.join(ws, "install", "setup.bash"), pkg, os.path.join(base, "install_run"),
                             os.path.join(ws, "install", "lib", "fgddf_ros"))


def test_an_outer_workspace_built_with_catkin_build(copy):
    if shutil.which("catkin") is None:
        pytest.skip("catkin-tools (catkin build) is not installed")
    base, pkg = copy
    ws = os.path.join(base, "tools")
    os.makedirs(os.path.join(ws, "src"))
    os.symlink(pkg, os.path.join(ws, "src", "fgddf_ros"))   # the same clone, in a second workspace
    env = clean_env()
    sh(["catkin", "init"], ws, env, os.path.join(base, "catkin_init.log"))
    sh(["catkin", "config", "--cmake-args", "-DPYTHON_EXECUTABLE=/usr/bin/python3"], ws, env,
       os.path.join(base, "catkin_config.log"))
    sh(["catkin", "build", "--no-status", "--no-notify"], ws, env, os.path.join(base, "catkin_build.log"))
    start_one_robot_each_way(os.path.join(ws, "devel", "setup.bash"), pkg, os.path.join(base, "tools_run"),
                             os.path.join(ws, "devel", "lib", "fgddf_ros"))
