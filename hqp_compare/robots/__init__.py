"""Robots: the model interface, the configuration a step reads, and the models."""

from .base import Configuration, Robot
from .planar_arm import PlanarArm, PlanarConfiguration

__all__ = ["Configuration", "PlanarArm", "PlanarConfiguration", "Robot"]
