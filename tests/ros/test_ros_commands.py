"""The ROS commands as a user types them (real roscore, roslaunch, rosbag):

* ``fgddf experiment``, ``make demo`` and ``fgddf run-bag`` on a scenario whose fusion nodes refuse
  it (``config/sim_5r6t.yaml`` with robot1 estimating a second robot's pose: two controlled poses,
  one odometry) end as soon as the first node dies, long before the run would, and print that node's
  error;
* ``fgddf experiment`` works the same with the workspace sourced (``source catkin_ws/devel/
  setup.bash``: ``fgddf_ros`` is then imported through catkin's devel relay) and without, from the
  repository and from another directory.
"""
import os
import subprocess
import sys
import time

from fgddf_ros.analysis.bagio import read_bag
from fgddf_ros.ros import processes

from conftest import CONFIG, ROOT, require_ros

require_ros()

FGDDF = os.path.join(os.path.dirname(sys.executable), "fgddf")
def refused(d):
    """sim_5r6t with robot1 estimating robot2's pose as well: its fusion node refuses it (one odometry
    per robot); the path of the scenario written into ``d``."""
    import yaml
    with open(os.path.join(CONFIG, "sim_5r6t.yaml")) as f:
        raw = yaml.safe_load(f)
    raw["robots"]["robot1"]["variables"].insert(1, "r2")
    path = os.path.join(str(d), "sim_5r6t_two_poses.yaml")
    with open(path, "w") as f:
        yaml.safe_dump(raw, f)
    return path


BODIES = ["T%d" % i for i in range(1, 7)] + ["jackal%d" % i for i in range(1, 6)]
#: the run the refused scenario would take: 5 robots' start-up (3 + 2.5 per robot) and --duration
DURATION = 60.0
FULL_RUN = 3.0 + 2.5 * 5 + DURATION


def no_workspace_env():
    """A shell without any sourced workspace."""
    env = {k: v for k, v in os.environ.items()
           if not (k.startswith("ROS") or k in ("CMAKE_PREFIX_PATH", "PYTHONPATH", "LD_LIBRARY_PATH",
                                                 "PKG_CONFIG_PATH", "CATKIN_SHELL", "_CATKIN_SETUP_DIR"))}
    return env


def sourced_env():
    """A shell after ``source catkin_ws/devel/setup.bash``."""
    return processes.workspace_env()


def timed(cmd, env, cwd, timeout):
    t = time.time()
    res = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout,
                         stdin=subprocess.DEVNULL)
    return res, time.time() - t


def assert_ended_by_the_refusing_node(res, took, prog):
    print(res.stdout[-1500:], res.stderr[-3000:], "took %.1f s" % took)
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    err = res.stderr
    assert "%s: error: node /robot" % prog in err and "/fusion (started by roslaunch) died with exit code" in err, err
    assert "has 2 controlled poses (r1, r2); the node takes one odometry" in err, err   # the node's own error line
    assert "; stopping every process started" in err   # said at once, before the others are stopped
    assert took < FULL_RUN - 20.0, took   # it did not wait for the run's end


def test_fgddf_experiment_ends_when_a_node_refuses_the_scenario(tmp_path):
    res, took = timed([FGDDF, "experiment", refused(tmp_path), "--duration", "%g" % DURATION, "--out", str(tmp_path)],
                      sourced_env(), str(tmp_path), FULL_RUN + 120)
    assert_ended_by_the_refusing_node(res, took, "fgddf")
    assert "holds no fgddf_ros topics" not in res.stderr


def test_make_demo_ends_when_a_node_refuses_the_scenario(tmp_path):
    args = "--config %s --duration %g --out %s" % (refused(tmp_path), DURATION, tmp_path)
    res, took = timed(["make", "--no-print-directory", "-C", ROOT, "demo", "DEMO_ARGS=" + args], no_workspace_env(),
                      str(tmp_path), FULL_RUN + 300)
    assert_ended_by_the_refusing_node(res, took, "fgddf-demo")


def test_fgddf_run_bag_ends_when_a_node_refuses_the_scenario(tmp_path):
    from test_ros_run_bag import write_vrpn_bag
    mocap = str(tmp_path / "mocap.bag")
    write_vrpn_bag(mocap, BODIES, DURATION)
    res, took = timed([FGDDF, "run-bag", mocap, "--config", refused(tmp_path), "--rule", "hs_ci", "--out", str(tmp_path)],
                      sourced_env(), str(tmp_path), FULL_RUN + 120)
    assert_ended_by_the_refusing_node(res, took, "fgddf")


def test_fgddf_experiment_the_same_with_and_without_the_workspace_sourced_from_any_directory(tmp_path):
    hw = "config/hardware_2r5t.yaml"
    runs = {   # name: (environment, current directory, scenario path as typed there)
        "sourced, in the repository": (sourced_env(), ROOT, hw),
        "not sourced, elsewhere": (no_workspace_env(), str(tmp_path), os.path.join(ROOT, hw)),
    }
    for name, (env, cwd, config) in runs.items():
        root = subprocess.run([sys.executable, "-c", "import fgddf_ros; print(fgddf_ros.ROOT)"], env=env, cwd=cwd,
                              capture_output=True, text=True, timeout=60)
        assert root.stdout.strip() == os.path.realpath(ROOT), (name, root.stdout, root.stderr)
        out = str(tmp_path / name.replace(" ", "_").replace(",", ""))
        res, took = timed([FGDDF, "experiment", config, "--duration", "3", "--out", out], env, cwd, 300)
        print(name, res.stdout[-800:], res.stderr[-1500:], "took %.1f s" % took)
        assert res.returncode == 0, (name, res.stderr[-2000:])
        assert "worst direction" in res.stdout and "wrote %s/" % out in res.stdout, name
        bag = read_bag(os.path.join(out, "hardware_2r5t_hs_cf_p1.bag"))
        assert sorted(bag.estimates) == ["robot1", "robot2"] and all(len(e) >= 25 for e in bag.estimates.values())
