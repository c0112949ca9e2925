"""Layer 1, the scenario: one YAML schema, validated at load, that drives the Monte Carlo
study, the ROS nodes and replay alike.

``spec`` holds the declarative records (frozen dataclasses), ``loader`` reads and validates
YAML into them (one function per section), ``yaml_nodes`` the key-path-aware YAML helpers,
``chain`` writes the paper's chain scenarios. Imports only :mod:`fgddf_ros.engine`.
"""
from .loader import Scenario, load_scenario
from .yaml_nodes import ScenarioError

__all__ = ["Scenario", "ScenarioError", "load_scenario"]
