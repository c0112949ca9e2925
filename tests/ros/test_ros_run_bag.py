"""The team on a recorded motion-capture bag (README, "Running the robots on a recorded mocap bag"),
with a private roscore on a free loopback port, real roslaunch, rosbag record and rosbag play:

* the README's code block of the procedure by hand, extracted from README.md and run as written
  by bash in a directory holding ``mocap.bag`` and ``config/``: every step is recorded, from
  step 0 on, and fused by both robots (but for a few inputs that a loaded machine delivers late);
* ``fgddf run-bag`` on the same kind of bag: the same, evaluated against the bag's motion capture;
* a body the team needs that the bag lacks, and an unknown ``--bodies`` name: errors naming them.

The bags are vrpn_client_ros-shaped: epoch stamps, 100 Hz, body names that differ from the
scenario's (mapped by ``--bodies``) and a body nobody uses (``Wand``).
"""
import math
import os
import re
import subprocess
import sys
import time


from fgddf_ros.ros import processes

from conftest import CONFIG, ROOT, require_ros

require_ros()

HW = os.path.join(CONFIG, "hardware_2r5t.yaml")
#: an epoch-sized first stamp that is not a multiple of dt (as a real mocap recording)
T0 = 1765900000.037
DT = 0.1
#: the bag's names of the scenario's bodies (those of the README's example) and one body nobody uses
BAG_BODIES = ["Target01", "Target02", "Target03", "Target04", "Target05", "JackalA", "JackalB", "Wand"]
BODIES = "T1=Target01,T2=Target02,T3=Target03,T4=Target04,T5=Target05,robot1=JackalA,robot2=JackalB"
NEIGHBOUR = {"robot1": "robot2", "robot2": "robot1"}
#: the marker before the README's code block that this test runs
MARKER = "<!-- test_ros_run_bag.py runs the next code block as written -->"


def write_vrpn_bag(path, bodies, duration, rate=100.0):
    """``/vrpn_client_node/<body>/pose`` (PoseStamped) of ``bodies`` at ``rate`` Hz from :data:`T0`."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    PoseStamped, Header, Time = T["geometry_msgs/msg/PoseStamped"], T["std_msgs/msg/Header"], \
        T["builtin_interfaces/msg/Time"]
    Pose, Point, Quat = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    base = int(round(T0 * 1e9))
    with Writer(path) as w:
        conns = {b: w.add_connection("/vrpn_client_node/%s/pose" % b, "geometry_msgs/msg/PoseStamped",
                                     typestore=ts) for b in bodies}
        for k in range(int(round(duration * rate))):
            ns = base + int(round(k * 1e9 / rate))
            t = (ns - base) * 1e-9
            for i, b in enumerate(bodies):
                msg = PoseStamped(header=Header(seq=k, stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9),
                                                frame_id="world"),
                                  pose=Pose(position=Point(x=-4.0 + 0.5 * t + i, y=2.0 * math.sin(0.3 * t + i), z=0.0),
                                            orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0)))
                w.write(conns[b], ns, ts.serialize_ros1(msg, "geometry_msgs/msg/PoseStamped"))


def readme_block():
    """The bash block after :data:`MARKER` in README.md, as written."""
    with open(os.path.join(ROOT, "README.md")) as f:
        text = f.read()
    assert text.count(MARKER) == 1, "README.md must mark the procedure's block once"
    m = re.search(r"```bash\n(.*?)```", text[text.index(MARKER):], re.S)
    assert m, "no bash block after the marker"
    return m.group(1)


def user_env(port, d):
    """A user's shell: the workspace sourced, ROS tools on Debian's python, fgddf on the PATH."""
    env = processes.ros_env(port, os.path.join(d, "ros_home"))
    env["PATH"] = env["PATH"] + ":" + os.path.dirname(sys.executable)   # .venv/bin: fgddf
    return env


#: (robot, target) of the scenario: each has a truth, so each has a row of the evaluation
TARGETS = {("robot1", "T1"), ("robot1", "T2"), ("robot1", "T3"), ("robot2", "T3"), ("robot2", "T4"),
           ("robot2", "T5")}


def evaluated_targets(stdout):
    """(robot, target) of the evaluation table rows with a finite RMSE (``fgddf evaluate``'s print)."""
    out = set()
    for ln in stdout.splitlines():
        f = ln.split()
        if len(f) > 5 and re.match(r"^robot[12]$", f[0]) and f[3].startswith("T"):
            float(f[5])   # the RMSE column is a number
            out.add((f[0], f[3]))
    return out


#: steps of 1..78 in which a robot may miss its neighbour's message or its measurements: inputs that
#: reach a node more than ``~latency`` (30 ms of the bag's clock) after their step are, by design, not
#: waited for (counted, docs/ros.md "Steps and the shared clock"); a VM that stalls a node that long now and then is
#: not a failure of the procedure. The recorder's part has no tolerance: every step, from step 0
MISSES = 3


def assert_every_step_fused_and_recorded(bag_path, last):
    """Both robots' estimates of every step 0..``last`` are in the bag (the recorder was there
    first), on the bag's clock, and all but :data:`MISSES` of steps 1..``last`` have measurements
    and the neighbour's message fused."""
    from fgddf_ros.analysis.bagio import read_bag
    bag = read_bag(bag_path)
    assert sorted(bag.estimates) == ["robot1", "robot2"]
    for r, ests in bag.estimates.items():
        steps = {e.step: e for e in ests}
        assert min(steps) == 0, (r, sorted(steps)[:5])
        assert max(steps) >= last, (r, max(steps))
        unfused, unmeasured = [], []
        for k in range(1, last + 1):
            e = steps.get(k)
            assert e is not None, "%s: step %d not recorded" % (r, k)
            assert abs(e.stamp - (T0 + k * DT)) < 2e-3, (r, k, e.stamp)   # the bag's clock
            assert [s for s, _ in e.fused] in ([NEIGHBOUR[r]], []), (r, k, e.fused)
            if not e.fused:
                unfused.append(k)
            if not e.measurements:
                unmeasured.append(k)
        print("%s: steps without the neighbour's message %s, without measurements %s" % (r, unfused, unmeasured))
        assert len(unfused) <= MISSES and len(unmeasured) <= MISSES, (r, unfused, unmeasured)
    return bag


def test_the_readme_procedure_runs_as_written(tmp_path):
    d = str(tmp_path)
    write_vrpn_bag(os.path.join(d, "mocap.bag"), BAG_BODIES, 8.0)
    os.symlink(CONFIG, os.path.join(d, "config"))
    port = processes.free_port()
    env = user_env(port, d)
    core = processes.start_roscore(port, env, d)
    shell = None
    try:
        with open(os.path.join(d, "procedure.sh"), "w") as f:
            f.write(readme_block())
        shell = processes.Managed(["bash", os.path.join(d, "procedure.sh")], env, os.path.join(d, "procedure.log"),
                                  cwd=d)
        t_end = time.time() + 240
        while shell.alive() and time.time() < t_end:
            time.sleep(0.2)
        assert not shell.alive(), "the README procedure did not end within 240 s:\n" + shell.output()[-3000:]
        assert shell.proc.returncode == 0, shell.output()[-3000:]
    finally:
        if shell is not None:
            shell.stop()
        core.stop()
    bag = assert_every_step_fused_and_recorded(os.path.join(d, "run.bag"), 78)
    # the recorded poses carry the scenario's body names (the renamed playback): the truth of the evaluation
    assert sorted(bag.mocap) == ["jackal1", "jackal2", "target1", "target2", "target3", "target4", "target5"]
    assert evaluated_targets(shell.output()) == TARGETS, shell.output()[-3000:]
    assert os.path.exists(os.path.join(d, "run_eval", "summary.json"))


def test_fgddf_run_bag_runs_the_team_and_evaluates_against_the_bag(tmp_path):
    d = str(tmp_path)
    mocap = os.path.join(d, "mocap.bag")
    write_vrpn_bag(mocap, BAG_BODIES, 8.0)
    out = os.path.join(d, "out")
    t = time.time()
    res = subprocess.run([os.path.join(os.path.dirname(sys.executable), "fgddf"), "run-bag", mocap, "--config", HW,
                          "--rule", "hs_cf", "--bodies", BODIES, "--out", out], capture_output=True, text=True,
                         timeout=240, cwd=d)
    print(res.stdout[-3000:], res.stderr[-2000:], "took %.0f s" % (time.time() - t))
    assert res.returncode == 0, res.stderr[-3000:]
    assert "/vrpn_client_node/JackalA/pose as /vrpn_client_node/jackal1/pose" in res.stdout
    assert "Wand" not in res.stdout.split("\n")[0]   # a body nobody subscribes to is not played
    bag = assert_every_step_fused_and_recorded(os.path.join(out, "hardware_2r5t_hs_cf_p1.bag"), 78)
    assert "T3" in res.stdout and "against the centralized filter" in res.stdout
    # evaluated with the bag's motion capture as truth: every target has an RMSE
    assert evaluated_targets(res.stdout) == TARGETS, res.stdout[-3000:]
    assert bag.settings["robot1"].rule == "hs_cf"


def test_a_body_the_bag_lacks_and_an_unknown_name_are_errors_naming_them(tmp_path):
    mocap = str(tmp_path / "mocap.bag")
    write_vrpn_bag(mocap, BAG_BODIES, 0.2)
    fgddf = os.path.join(os.path.dirname(sys.executable), "fgddf")

    def run(*args):
        return subprocess.run([fgddf, "run-bag", mocap, "--config", HW] + list(args), capture_output=True,
                              text=True, timeout=60)

    # the scenario's own names: the bag has none of them
    res = run("--rule", "hs_cf")
    assert res.returncode == 2
    assert "bag mocap.bag has no pose of body 'jackal1' (robot1's own body" in res.stderr, res.stderr
    assert "'target3' (target T3, measured by robot1, robot2; --bodies T3=BODY names it" in res.stderr
    assert "/vrpn_client_node/Wand/pose" in res.stderr   # what the bag has
    res = run("--bodies", BODIES.replace("JackalB", "Jackal_B"))
    assert res.returncode == 2
    assert "no pose of body 'Jackal_B' (robot2's own body, for its bias measurements; given by --bodies)" \
        in res.stderr, res.stderr
    assert "jackal1" not in res.stderr.split(";")[0]
    res = run("--bodies", "T9=Target09")
    assert res.returncode == 2 and "--bodies: 'T9' is not a target, robot or body of scenario hardware_2r5t" \
        in res.stderr, res.stderr
    # what the manual procedure records and plays
    res = run("--bodies", BODIES, "--print", "play")
    assert res.returncode == 0, res.stderr
    args = res.stdout.split()
    assert args.index("--topics") == 7 and "/vrpn_client_node/JackalA/pose:=/vrpn_client_node/jackal1/pose" in args
    assert sorted(args[8:]) == sorted("/vrpn_client_node/%s/pose" % b for b in BAG_BODIES if b != "Wand")

