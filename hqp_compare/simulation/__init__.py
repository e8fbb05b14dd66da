"""Closed-loop inverse kinematics: cases, the simulator and its traces."""

from .case import Case
from .clik import SimulationError, Trace, simulate

__all__ = ["Case", "SimulationError", "Trace", "simulate"]
