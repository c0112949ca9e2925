"""The live view: rviz with ``config/team.rviz`` under Xvfb, on a played bag.

``replay.launch bag:=bags/hardware_hs_cf_p1.0.bag rviz:=true`` starts the team-view node and
rviz; the test checks that rviz loads the configuration and keeps running without an error in
its log, that the team view publishes what the configuration shows (the motion capture and the
robots, the link coloured by its last outcome - fused, green - and both robots' 2-sigma
ellipses, one colour per robot), and that the screen is not blank (a screenshot by ``xwd``).
``config/team.rviz`` is also checked to be the generator's output for its scenario.
Where rviz or Xvfb is not installed the module is skipped with one line saying which.
"""
import os
import shutil
import struct
import subprocess
import time

import numpy as np
import pytest
import yaml

from conftest import CONFIG, ROOT, require_ros, wait_until

require_ros()

from fgddf_ros.ros import processes  # noqa: E402
from fgddf_ros.ros.rvizgen import team_rviz  # noqa: E402
from fgddf_ros.ros.team_view import OUTCOME_COLORS, robot_color  # noqa: E402  (imports rospy)
from fgddf_ros.scenario.loader import load_scenario  # noqa: E402

MISSING = [t for t in ("rviz", "Xvfb", "xwd") if shutil.which(t) is None]
if MISSING:
    pytest.skip("live view: %s not installed (Debian: rviz, xvfb, x11-apps)" % ", ".join(MISSING),
                allow_module_level=True)

HW = os.path.join(CONFIG, "hardware_2r5t.yaml")
BAG = os.path.join(ROOT, "bags", "hardware_hs_cf_p1.0.bag")


def test_the_shipped_rviz_config_is_the_generated_one():
    with open(os.path.join(CONFIG, "team.rviz")) as f:
        assert yaml.safe_load(f) == team_rviz(load_scenario(HW))


def _free_display():
    for n in range(90, 200):
        if not os.path.exists("/tmp/.X11-unix/X%d" % n) and not os.path.exists("/tmp/.X%d-lock" % n):
            return n
    raise AssertionError("no free X display number")


def xwd_to_rgb(data):
    """An ``xwd`` (X Window Dump, 24/32-bit TrueColor, LSB first) screenshot as an (h, w, 3) array."""
    h = struct.unpack(">25I", data[:100])
    header, width, height, bpl, byte_order, ncolors = h[0], h[4], h[5], h[12], h[7], h[19]
    off = header + 12 * ncolors
    px = np.frombuffer(data[off:off + bpl * height], dtype=np.uint8).reshape(height, bpl)[:, :4 * width]
    px = px.reshape(height, width, 4)
    return px[:, :, [2, 1, 0]] if byte_order == 0 else px[:, :, [1, 2, 3]]


def _colours(shot):
    """Number of distinct colours of an xwd screenshot (1 for a blank screen)."""
    return len(np.unique(xwd_to_rgb(shot).reshape(-1, 3), axis=0))


def _rviz_died(launch):
    """roslaunch reported rviz's process dead (a crashed node stays in ``rosnode list``)."""
    return any("[rviz-" in line and "has died" in line for line in launch.output().splitlines())


@pytest.fixture(scope="module")
def view(ros_master, rospy_node, tmp_path_factory):
    from visualization_msgs.msg import MarkerArray
    env, d = ros_master
    out = str(tmp_path_factory.mktemp("rviz"))
    n = _free_display()
    xvfb = processes.Managed(["Xvfb", ":%d" % n, "-screen", "0", "1280x800x24", "-nolisten", "tcp"], env,
                             os.path.join(out, "xvfb.log"))
    got = {"truth": [], "links": [], "estimates": []}
    subs = [rospy_node.Subscriber("/team/%s" % k, MarkerArray, got[k].append, queue_size=50) for k in got]
    launch = None
    try:
        wait_until(lambda: os.path.exists("/tmp/.X11-unix/X%d" % n), 20, "Xvfb")
        # Mesa's softpipe, not llvmpipe: llvmpipe's JIT segfaulted rviz intermittently on the CI machine
        # (dmesg: "rviz ... segfault ... in libLLVM-15.so.1" at OpenGL start-up)
        venv = dict(env, DISPLAY=":%d" % n, LIBGL_ALWAYS_SOFTWARE="1", GALLIUM_DRIVER="softpipe")
        launch = processes.roslaunch(os.path.join(ROOT, "launch", "replay.launch"),
                                     {"bag": BAG, "rviz": "true", "config": HW, "delay": 4}, venv,
                                     os.path.join(out, "replay.log"))
        robots = set(load_scenario(HW).robots)

        def every_robot_drawn():   # (on a loaded machine one robot's estimates can reach the view later)
            return (all(any(m.markers for m in v) for v in got.values())
                    and {m.ns.split("/")[0] for m in got["estimates"][-1].markers} == robots)
        wait_until(every_robot_drawn, 60, "the team view's markers, with every robot's estimates")
        time.sleep(3.0)
        seen = {k: list(v) for k, v in got.items()}   # the view's markers 3 s into the played bag
        # rviz draws a few frames of them: screenshots until the scene is drawn (a loaded machine can take
        # more than a few seconds for the first frame), at most 30 s; the test asserts on the last one
        deadline = time.monotonic() + 30.0
        while True:
            time.sleep(1.0)
            assert launch.alive(), launch.output()[-3000:]
            shot = subprocess.run(["xwd", "-root", "-silent", "-display", ":%d" % n], capture_output=True,
                                  timeout=20).stdout
            if _colours(shot) > 50 or _rviz_died(launch) or time.monotonic() > deadline:
                break
        rviz_alive = "rviz" in subprocess.run(["rosnode", "list"], env=venv, capture_output=True, text=True,
                                              timeout=20).stdout and not _rviz_died(launch)
    finally:
        for s in subs:
            s.unregister()
        if launch is not None:
            launch.stop()
        xvfb.stop()
        import rosgraph
        rosgraph.Master("/fgddf_tests").setParam("/use_sim_time", False)
    logs = []
    for root, _, files in os.walk(env["ROS_LOG_DIR"]):
        logs += [os.path.join(root, f) for f in files if f.startswith("rviz") and f.endswith(".log")]
    return seen, shot, rviz_alive, logs, out


def test_rviz_loads_the_team_view_and_runs_without_errors(view):
    got, shot, rviz_alive, logs, out = view
    assert rviz_alive
    assert logs, "no rviz log"
    text = "".join(open(p, errors="replace").read() for p in logs)
    # Debian's rviz prints "[rospack] Error: no such package media_export" (a packaging quirk, not ROS's
    # logger); rviz's own errors are ROS log lines "[ERROR]" / "[FATAL]"
    assert "[ERROR]" not in text and "[FATAL]" not in text, text[-2000:]
    assert "rviz version" in text
    img = xwd_to_rgb(shot)
    assert img.shape[0] >= 700 and img.shape[1] >= 1000
    assert _colours(shot) > 50        # a rendered scene, not a blank screen
    from matplotlib import pyplot as plt
    plt.imsave(os.path.join(out, "team_view.png"), img[:720, :1000])


def test_the_team_view_shows_truth_robots_links_and_each_robots_ellipses(view):
    got, _, _, _, _ = view
    sc = load_scenario(HW)
    last = {k: next(m for m in reversed(v) if m.markers) for k, v in got.items()}
    ns = [m.ns for m in last["truth"].markers]
    assert ns.count("targets") == 5 and ns.count("robots") == 2
    link = last["links"].markers[0]
    assert len(link.points) == 2
    assert (link.color.r, link.color.g, link.color.b) == pytest.approx(OUTCOME_COLORS["fused"])   # p = 1 bag
    # the bag predates Estimate.processed: the view decodes each publisher's own definition
    from rosbags.rosbag1 import Reader
    from fgddf_ros.analysis.bagio import _msgdef_text
    with Reader(BAG) as rd:
        assert all("processed" not in _msgdef_text(c) for c in rd.connections if c.msgtype == "fgddf_ros/msg/Estimate")
    by_robot = {}
    for m in last["estimates"].markers:
        by_robot.setdefault(m.ns.split("/")[0], []).append(m)
    assert sorted(by_robot) == ["robot1", "robot2"]
    for r, ms in by_robot.items():
        assert len(ms) == len([v for v in sc.robots[r].variables if v.kind.value == "target"])
        assert all((m.color.r, m.color.g, m.color.b) == pytest.approx(robot_color(sc, r)) for m in ms)
        assert all(len(m.points) == 33 for m in ms)


def test_the_team_view_decodes_estimates_of_their_own_definition_and_nothing_else():
    """An Estimate arrives with its publisher's definition (any version) and decodes by it; a foreign
    type published on an estimate topic is refused before any code is generated for it."""
    import io
    from types import SimpleNamespace
    from fgddf_ros.msg import Estimate
    from fgddf_ros.ros.team_view import TeamView
    view = TeamView.__new__(TeamView)   # the decoder alone: no subscriptions
    view.types = {}
    msg = Estimate(robot="robot2", step=7, variables=["T3"], dims=[2], mean=[1.0, 2.0],
                   covariance=[1.0, 0.0, 0.0, 1.0], processed=12.5)
    buff = io.BytesIO()
    msg.serialize(buff)
    raw = SimpleNamespace(_buff=buff.getvalue(), _connection_header={
        "type": "fgddf_ros/Estimate", "md5sum": Estimate._md5sum, "message_definition": Estimate._full_text})
    got = view._decode(raw)
    assert (got.robot, got.step, list(got.mean), got.processed) == ("robot2", 7, [1.0, 2.0], 12.5)
    foreign = SimpleNamespace(_buff=b"", _connection_header={"type": "std_msgs/String", "md5sum": "0",
                                                             "message_definition": "string data"})
    with pytest.raises(ValueError, match="std_msgs/String"):
        view._decode(foreign)
    assert list(view.types) == [Estimate._md5sum]
