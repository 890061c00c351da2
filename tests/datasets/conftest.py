"""Helpers shared by the adapter tests."""

from __future__ import annotations

import zlib


def assert_same_frame_chunks(a, b, names=("frames/image", "frames/depth")) -> None:
    """Every stored chunk (one per frame) of the datasets ``names`` of two open HDF5 files holds
    the same bytes through the same filters: what ``prepare --workers N`` stores equals what one
    process stores.

    Deflated chunks are compared inflated. ISA-L's deflate does not always encode the same input
    to the same stream (a 24-byte frame came out in two valid encodings in two threads of one
    process, both inflating to its bytes), so the compressed bytes may differ where the stored
    values cannot.
    """
    for name in names:
        da, db = a[name], b[name]
        assert len(da) == len(db) > 0, name
        assert (da.compression, da.shuffle, da.chunks) == (db.compression, db.shuffle, db.chunks), name
        for i in range(len(da)):
            index = (i,) + (0,) * (da.ndim - 1)
            (mask_a, chunk_a), (mask_b, chunk_b) = da.id.read_direct_chunk(index), db.id.read_direct_chunk(index)
            if da.compression == "gzip":
                chunk_a, chunk_b = zlib.decompress(chunk_a), zlib.decompress(chunk_b)
            assert mask_a == mask_b and chunk_a == chunk_b, (name, i)
