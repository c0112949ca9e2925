"""Python packaging for catkin (catkin_python_setup) and for the project's venv (pip -e)."""
from setuptools import setup
from catkin_pkg.python_setup import generate_distutils_setup

setup(**generate_distutils_setup(
    packages=["fgddf_ros", "fgddf_ros.engine", "fgddf_ros.ros"],
    package_dir={"": "."},
    entry_points={"console_scripts": ["fgddf = fgddf_ros.cli:main"]},
))
