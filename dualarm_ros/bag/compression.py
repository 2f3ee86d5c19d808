"""Chunk compression: the one table of names the writer and the repair path accept.

The names are those of ``--compression`` and of the MCAP chunk records (``"zstd"``,
``"lz4"``; ``"none"`` writes uncompressed chunks, whose compression field is empty).
"""

from __future__ import annotations

from dualarm_sim.recordings.errors import BagError

#: Compression name -> the member of ``mcap.writer.CompressionType`` it selects.
COMPRESSION = {"zstd": "ZSTD", "lz4": "LZ4", "none": "NONE"}


def compression_type(name: str):
    """The ``mcap.writer.CompressionType`` for ``name``; BagError for an unknown name.

    >>> compression_type("zstd").name
    'ZSTD'
    >>> compression_type("gzip")
    Traceback (most recent call last):
    ...
    dualarm_sim.recordings.errors.BagError: compression 'gzip' unknown: allowed are 'zstd', 'lz4', 'none'
    """
    if name not in COMPRESSION:
        allowed = ", ".join(repr(n) for n in COMPRESSION)
        raise BagError(f"compression {name!r} unknown: allowed are {allowed}")
    from mcap.writer import CompressionType  # mcap is imported only where a bag is written

    return CompressionType[COMPRESSION[name]]


def chunk_compression(name: str) -> str:
    """The compression field of the MCAP chunks for ``name``; BagError for an unknown name.

    >>> chunk_compression("zstd"), chunk_compression("none")
    ('zstd', '')
    """
    compression_type(name)
    return "" if name == "none" else name
