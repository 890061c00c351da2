"""depthbench: metric monocular depth from visual-inertial data, made measurable."""

__version__ = "0.1.0"
