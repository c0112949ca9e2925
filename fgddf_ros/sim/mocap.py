"""Motion-capture frames of a simulated run: what the mocap simulator publishes, marker
confusions included.

The paper's hardware runs show motion-capture outliers when a target passes close to a robot:
the system takes the robot's markers for the target's. With ``truth.mocap_outliers.radius`` > 0,
each pose of a target that is within ``radius`` of a robot body is, with probability ``prob``,
published at that robot's position. The clean truth is kept beside it (the simulator publishes
it on :data:`TRUTH_PREFIX`), so an evaluation still measures errors against the truth.
"""
import numpy as np

from ..engine import Kind
from ..scenario.spec import TRUTH_PREFIX
from .recording import MOCAP_OUTLIER_STREAM

__all__ = ["TRUTH_PREFIX", "MocapFrames", "mocap_frames", "robot_pose", "robot_position"]


def robot_position(index):
    """Where the simulator puts robot number ``index`` (scenario order) that has no pose variable:
    standing at (3 i, -3)."""
    return 3.0 * index, -3.0


def robot_pose(sc, robot):
    """The pose variable (``kind: pose``) of ``robot``, or None (a robot that only estimates its
    bias stands still in the simulator)."""
    return next((v for v in sc.robots[robot].variables if v.kind is Kind.POSE), None)


class MocapFrames:
    """Positions of every body at every step of a run, as published and as true.

    Attributes
    ----------
    targets : list of (body, Variable, position indices)
    robots : list of (body, (x, y))
        Each robot body and its first position: a robot with a pose variable moves with its
        simulated truth (its yaw too), the others stand at :func:`robot_position`.
    truth, published : dict body -> ndarray (steps, 2)
    yaw : dict body -> ndarray (steps,) or None (heading from the velocity of 4-state targets, a
        robot's simulated heading)
    outlier : dict body -> bool ndarray (steps,)
    """

    def __init__(self, targets, robots, truth, published, yaw, outlier):
        self.targets, self.robots = targets, robots
        self.truth, self.published, self.yaw, self.outlier = truth, published, yaw, outlier

    @property
    def outliers(self):
        """Number of published poses that are marker confusions."""
        return int(sum(int(o.sum()) for o in self.outlier.values()))


def mocap_frames(sc, rec):
    """The :class:`MocapFrames` of recording ``rec`` of scenario ``sc``.

    One uniform draw per (step, target body) from the stream ``[seed, MOCAP_OUTLIER_STREAM]``,
    whether or not the target is near a robot: the same seed gives the same confusions for any
    radius, and the other draws of the seed are unchanged.
    """
    cfg = sc.truth.mocap_outliers
    steps = rec.truth[next(iter(rec.truth))].shape[0]
    targets = [(sc.vicon.bodies[v], v, list(sc.specs[v].position)) for v in sc.global_variables
               if v.kind is Kind.TARGET]
    moving = {}   # robot body -> its pose variable
    robots = []
    for i, (r, rb) in enumerate(sc.robots.items()):
        if not rb.vicon_body:
            continue
        pose = robot_pose(sc, r)
        if pose is not None:
            moving[rb.vicon_body] = pose
            robots.append((rb.vicon_body, tuple(float(x) for x in rec.truth[pose][0, :2])))
        else:
            robots.append((rb.vicon_body, robot_position(i)))
    truth, published, yaw, outlier = {}, {}, {}, {}
    u = np.random.default_rng([int(rec.seed), MOCAP_OUTLIER_STREAM]).random((steps, len(targets)))
    # every robot body's position at every step: (steps, robots, 2)
    rxy = np.stack([rec.truth[moving[b]][:, :2] if b in moving else np.tile(np.asarray(p, dtype=float), (steps, 1))
                    for b, p in robots], axis=1) if robots else np.zeros((steps, 0, 2))
    t = np.arange(steps) * sc.dt   # time after step 0 of each frame
    window = (t >= cfg.start - 1e-9) & ((t < cfg.start + cfg.duration - 1e-9) if cfg.duration > 0 else True)
    for j, (b, v, pos) in enumerate(targets):
        x = rec.truth[v]
        xy = x[:, pos].astype(float)
        truth[b] = xy
        yaw[b] = np.arctan2(x[:, 3], x[:, 1]) if v.dim == 4 else None
        pub, flag = xy.copy(), np.zeros(steps, dtype=bool)
        if cfg.radius > 0.0 and rxy.shape[1]:
            d = np.linalg.norm(xy[:, None, :] - rxy, axis=2)   # (steps, robots)
            near = d.argmin(axis=1)
            flag = (d[np.arange(steps), near] <= cfg.radius) & (u[:, j] < cfg.prob) & window
            if cfg.bodies and b not in cfg.bodies:
                flag[:] = False
            pub[flag] = rxy[np.flatnonzero(flag), near[flag]]
        published[b], outlier[b] = pub, flag
    for i, (b, p) in enumerate(robots):
        truth[b] = published[b] = rxy[:, i, :].copy()
        yaw[b] = rec.truth[moving[b]][:, 2].astype(float) if b in moving else None
        outlier[b] = np.zeros(steps, dtype=bool)
    return MocapFrames(targets, robots, truth, published, yaw, outlier)
