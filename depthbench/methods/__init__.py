"""Depth methods: one plug-in per method, the networks and losses they share, and the training loop.

The methods are declared in :data:`METHODS` and imported only when used.
"""

from depthbench.methods.registry import METHODS

__all__ = ["METHODS"]
