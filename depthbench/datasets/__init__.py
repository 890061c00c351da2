"""Datasets: the HDF5 sequence format (writer, reader, validation) and one adapter per dataset.

Importing this package is cheap; the adapters are plug-ins in :data:`DATASETS` and are imported
only when used.
"""

from depthbench.datasets.registry import DATASETS

__all__ = ["DATASETS"]
