"""Python packaging for catkin (catkin_python_setup) and for the project's venv (pip -e)."""
from setuptools import setup
from catkin_pkg.python_setup import generate_distutils_setup

setup(**generate_distutils_setup(
    packages=["fgddf_ros", "fgddf_ros.engine", "fgddf_ros.scenario", "fgddf_ros.runtime", "fgddf_ros.analysis",
              "fgddf_ros.sim", "fgddf_ros.ros", "fgddf_ros.programs"],
    package_dir={"": "."},
    entry_points={"console_scripts": ["fgddf = fgddf_ros.programs.cli:main"]},
))
