"""Closed-loop inverse kinematics: cases, the simulator and its traces."""

from .case import Case
from .clik import SimulationError, simulate
from .trace import Trace

__all__ = ["Case", "SimulationError", "Trace", "simulate"]
