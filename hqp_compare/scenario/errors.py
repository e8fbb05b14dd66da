"""Errors raised while reading scenario files."""

from ..errors import ScenarioError

__all__ = ["ScenarioError"]
