"""Helpers shared by the adapter tests."""

from __future__ import annotations


def assert_same_frame_chunks(a, b, names=("frames/image", "frames/depth")) -> None:
    """Every stored chunk (one per frame) of the datasets ``names`` of two open HDF5 files is the
    same bytes: what ``prepare --workers N`` stores equals what one process stores."""
    for name in names:
        assert len(a[name]) == len(b[name]) > 0, name
        for i in range(len(a[name])):
            index = (i,) + (0,) * (a[name].ndim - 1)
            assert a[name].id.read_direct_chunk(index) == b[name].id.read_direct_chunk(index), (name, i)
