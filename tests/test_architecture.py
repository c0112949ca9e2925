"""The layers of fgddf_ros/ as the tree shows them, and the direction of every import.

Layers, lowest first (docs/architecture.md): a module may import from its own layer and
the layers below it, never above; only ``ros`` (and ``programs``, which starts ROS
processes) may import rospy or any ROS message package.
"""
import ast
import os

from conftest import ROOT

PKG = os.path.join(ROOT, "fgddf_ros")
LAYERS = ["engine", "scenario", "runtime", "analysis", "sim", "ros", "programs"]
ROS_MODULES = {"rospy", "rosbag", "genpy", "rosgraph", "roslib", "roslaunch", "std_msgs", "geometry_msgs",
               "diagnostic_msgs", "visualization_msgs", "nav_msgs"}


def modules():
    for layer in LAYERS:
        for d, _, files in os.walk(os.path.join(PKG, layer)):
            for f in files:
                if f.endswith(".py"):
                    path = os.path.join(d, f)
                    rel = os.path.relpath(path, ROOT)[:-3].replace(os.sep, ".")
                    yield layer, path, rel[: -len(".__init__")] if f == "__init__.py" else rel, f == "__init__.py"


def imports(path, module, is_init):
    """Absolute names of everything ``path`` imports (relative imports resolved)."""
    tree = ast.parse(open(path).read(), path)
    pkg = module.split(".") if is_init else module.split(".")[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(pkg[: len(pkg) - node.level + 1])
                name = base + ("." + node.module if node.module else "")
            else:
                name = node.module
            if node.module is None or node.level and not node.module:
                for a in node.names:   # from . import x: x may be a module
                    yield name + "." + a.name, node.lineno
            else:
                yield name, node.lineno


def layer_of(name):
    parts = name.split(".")
    if parts[0] != "fgddf_ros" or len(parts) < 2:
        return None
    if parts[1] == "msg":
        return "ros"
    return parts[1] if parts[1] in LAYERS else None


def test_the_tree_shows_the_layers():
    entries = sorted(e for e in os.listdir(PKG) if not e.startswith(("__pycache__", ".")))
    assert entries == sorted(LAYERS + ["__init__.py"]), entries


def test_no_module_imports_from_a_layer_above_it():
    bad = []
    for layer, path, module, is_init in modules():
        for name, line in imports(path, module, is_init):
            target = layer_of(name)
            if target is not None and LAYERS.index(target) > LAYERS.index(layer):
                bad.append("%s:%d imports %s (layer %s above %s)" % (os.path.relpath(path, ROOT), line, name,
                                                                    target, layer))
            top = name.split(".")[0]
            if top in ROS_MODULES and layer not in ("ros", "programs"):
                bad.append("%s:%d imports %s (ROS below the ros layer)" % (os.path.relpath(path, ROOT), line, name))
    assert not bad, "\n".join(bad)


def test_the_check_sees_a_violation(tmp_path):
    """The checker itself flags an upward import (so the test above cannot pass vacuously)."""
    p = tmp_path / "bad.py"
    p.write_text("from ..programs.cli import main\nimport rospy\n")
    names = [n for n, _ in imports(str(p), "fgddf_ros.engine.bad", False)]
    assert "fgddf_ros.programs.cli" in names and "rospy" in names
    assert layer_of("fgddf_ros.programs.cli") == "programs" and layer_of("fgddf_ros.msg") == "ros"
    assert sum(1 for _ in modules()) > 30
