"""Example hqp_compare plugin: the ``jacobian-transpose`` strategy."""

from .jacobian_transpose import JacobianTranspose

__all__ = ["JacobianTranspose"]
__version__ = "0.1.0"
