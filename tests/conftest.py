"""Shared helpers for the test-suite (pure engine tests need no ROS)."""
import os
import time

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, "config")


def wait_until(pred, timeout, what, poll=0.05):
    """``pred()`` once it is truthy, polled every ``poll`` s; AssertionError after ``timeout`` s."""
    t_end = time.time() + timeout
    while time.time() < t_end:
        v = pred()
        if v:
            return v
        time.sleep(poll)
    raise AssertionError("timed out after %.0f s waiting for %s" % (timeout, what))


def run_while_alive(launch, t_end, each=None, poll=0.2):
    """Until wall time ``t_end``: every ``poll`` s, fail (with the launch's log) if ``launch`` died,
    else call ``each()`` if given."""
    while time.time() < t_end:
        assert launch.alive(), launch.output()[-3000:]
        if each is not None:
            each()
        time.sleep(poll)


def require_ros():
    """Import rospy for a ROS test module, or skip the module where ROS is absent (the Noetic-
    stack venv of `make test-noetic` has no rospy). With FGDDF_REQUIRE_ROS=1 (`make test`)
    a missing rospy is an error, so a broken ROS install never passes as skipped tests."""
    if os.environ.get("FGDDF_REQUIRE_ROS") == "1":
        import rospy  # noqa: F401  (ImportError here fails the run)
        return rospy
    return pytest.importorskip("rospy", reason="ROS 1 (rospy) is not installed in this Python")


#: Python source that makes every import of a ROS module fail (prepend to a ``python -c`` script)
NO_ROS_PRELUDE = r"""
import sys
class _BlockRos:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('rospy', 'rosbag', 'genpy', 'rosgraph', 'roslib', 'std_msgs'):
            raise ImportError('no ROS here: ' + name)
sys.meta_path.insert(0, _BlockRos())
"""


def random_spd(rng, n, scale=1.0, cond=10.0):
    """A random symmetric positive-definite matrix with eigenvalues in [scale, scale*cond]."""
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    w = scale * np.exp(rng.uniform(0.0, np.log(cond), n))
    return (Q * w) @ Q.T


def weight_minimum(objective):
    """Smallest value of ``objective`` on [0, 1]: scipy's bounded scalar minimizer and both ends
    (an oracle for the CI and ICI weights, independent of their Newton/bisection solver)."""
    from scipy.optimize import minimize_scalar
    res = minimize_scalar(objective, bounds=(0.0, 1.0), method="bounded", options={"xatol": 1e-12})
    return min(objective(x) for x in (res.x, 0.0, 1.0))


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def psd_gap(L_upper, L_lower):
    """Largest eigenvalue of ``L_lower - L_upper``; <= 0 means ``L_lower <= L_upper`` (PSD order)."""
    return float(np.linalg.eigvalsh(L_lower - L_upper).max())


@pytest.fixture(scope="session")
def ros_master(tmp_path_factory):
    """A private roscore on a free loopback port for the whole session; stopped at the end.

    Sets ROS_MASTER_URI/ROS_IP for this process (rospy) and returns (env, tmpdir) for
    subprocesses (roslaunch, nodes).
    """
    from fgddf_ros.ros import processes
    d = str(tmp_path_factory.mktemp("ros"))
    port = processes.free_port()
    env = processes.ros_env(port, os.path.join(d, "ros_home"))
    core = processes.start_roscore(port, env, d)
    os.environ["ROS_MASTER_URI"] = env["ROS_MASTER_URI"]
    os.environ["ROS_IP"] = "127.0.0.1"
    os.environ["ROS_HOME"] = env["ROS_HOME"]
    yield env, d
    try:
        import rospy
        if rospy.core.is_initialized():
            rospy.signal_shutdown("tests done")
    except ImportError:  # pragma: no cover
        pass
    core.stop()


@pytest.fixture(scope="session")
def rospy_node(ros_master):
    """This test process as one rospy node (init_node can run once per process)."""
    import rospy
    rospy.init_node("fgddf_tests", anonymous=True, disable_signals=True)
    return rospy
