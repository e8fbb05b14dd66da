"""Scenario files: one case or a seeded random suite, and the strategies to compare."""

from ..errors import ScenarioError
from .loader import Scenario, StrategySpec, load_scenario, scenario_summary

__all__ = ["Scenario", "ScenarioError", "StrategySpec", "load_scenario", "scenario_summary"]
