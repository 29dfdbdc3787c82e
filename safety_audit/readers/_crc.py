"""CRC-32 of recording data: the checksums MCAP keeps for its chunks, summary and data section.

ISA-L's CRC-32 (the ``isal`` package) is the same checksum as ``zlib.crc32`` (IEEE 802.3, the
same running value), tested against it, at about three times its speed on this project's
benchmark machine (12.4 GB/s against 3.7). Every chunk of an MCAP recording is checked before
its messages are used, and with zlib the check took half as long as decompressing the chunk:
a tenth of a one-hour audit. Like zlib's, it lets other threads run while it computes.
"""

from __future__ import annotations

from isal.isal_zlib import crc32

__all__ = ["crc32"]
