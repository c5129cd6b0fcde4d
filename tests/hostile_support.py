"""Builders of hostile input files (the failures of issue 15, item 5) for the tests.

Each returns or writes what a tester fed the CLI: a binary "motion", JSON and
BVH nested far deeper than any parser should recurse, a library whose .npy
header claims 6x10^12 elements, and ZIP bombs that inflate to gigabytes.
"""

from __future__ import annotations

import hashlib
import io
import json
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np

# A deflate stream of zeros built by hand: one literal 0, then matches of
# length 258 at distance 1 (13 bits each in the fixed Huffman code). Eight
# matches are 104 bits = 13 bytes, so once byte-aligned the stream is one
# 13-byte pattern repeated: gigabytes of zeros cost milliseconds to build and
# about 1/1300 of their size (zlib itself would need seconds per 100 MB).


class _Bits:
    def __init__(self) -> None:
        self.out = bytearray()
        self.acc = 0
        self.n = 0

    def bits(self, value: int, count: int) -> None:  # LSB first (header fields)
        self.acc |= value << self.n
        self.n += count
        while self.n >= 8:
            self.out.append(self.acc & 0xFF)
            self.acc >>= 8
            self.n -= 8

    def code(self, value: int, count: int) -> None:  # Huffman codes go MSB first
        self.bits(int(f"{value:0{count}b}"[::-1], 2), count)

    def match258(self) -> None:
        self.code(0b11000101, 8)  # length code 285 = 258
        self.code(0, 5)           # distance code 0 = 1

    def flush(self) -> bytes:
        if self.n:
            self.out.append(self.acc & 0xFF)
            self.acc, self.n = 0, 0
        return bytes(self.out)


def deflate_zeros(n_bytes: int) -> bytes:
    """A raw deflate stream (no zlib header) that inflates to ``n_bytes`` zero bytes (``n_bytes % 258 == 1``)."""
    matches, rest = divmod(n_bytes - 1, 258)
    assert rest == 0, "n_bytes must be 1 + 258 k"
    w = _Bits()
    w.bits(1, 1)            # BFINAL
    w.bits(1, 2)            # BTYPE = fixed Huffman
    w.code(0b00110000, 8)   # literal 0
    done = 0
    while w.n != 0 and done < matches:
        w.match258()
        done += 1
    head = w.flush() if w.n == 0 else None
    if head is None:  # (short streams never align)
        while done < matches:
            w.match258()
            done += 1
        w.code(0, 7)
        return w.flush()
    period = _Bits()
    for _ in range(8):
        period.match258()
    block = period.flush()
    assert len(block) == 13
    groups, tail = divmod(matches - done, 8)
    w = _Bits()
    for _ in range(tail):
        w.match258()
    w.code(0, 7)            # end of block
    return head + block * groups + w.flush()


def inflated_size(n_bytes: int) -> int:
    """The nearest size >= ``n_bytes`` that :func:`deflate_zeros` can make."""
    return n_bytes + (-(n_bytes - 1)) % 258


def zip_of_raw(members: list[tuple[str, bytes, int, int]]) -> bytes:
    """A ZIP built by hand from ``(name, raw deflate data, declared inflated size, crc)`` members.

    The declared size goes into both headers as given, so it may lie.
    """
    out = io.BytesIO()
    central = []
    for name, raw, size, crc in members:
        offset = out.tell()
        fname = name.encode()
        out.write(struct.pack("<4s5H3L2H", b"PK\x03\x04", 20, 0, 8, 0, 0x21, crc, len(raw), size, len(fname), 0))
        out.write(fname)
        out.write(raw)
        central.append(struct.pack("<4s6H3L5H2L", b"PK\x01\x02", 20, 20, 0, 8, 0, 0x21, crc, len(raw), size,
                                   len(fname), 0, 0, 0, 0, 0o644 << 16, offset) + fname)
    start = out.tell()
    for entry in central:
        out.write(entry)
    size_cd = out.tell() - start
    out.write(struct.pack("<4s4H2LH", b"PK\x05\x06", 0, 0, len(central), len(central), size_cd, start, 0))
    return out.getvalue()


def _document(arrays: dict) -> bytes:
    return json.dumps({"format": "upg-puppetry-motion-library", "schema_version": 1, "motions": [],
                       "arrays": arrays}).encode()


def zip_bomb_library(path: Path, inflated: int = 3 * 2**30, members: int = 1, lie: bool = False) -> Path:
    """A library file whose array member(s) inflate to ``inflated`` bytes in all.

    ``lie=True`` declares 1000 bytes for each member in the ZIP headers (the
    data still inflates to the full size).
    """
    size = inflated_size(inflated // members)
    raw = deflate_zeros(size)
    doc = _document({})
    entries = [("library.json", _raw_deflate(doc), len(doc), zlib.crc32(doc))]
    for k in range(members):
        entries.append((f"arrays/m0000/bomb{k}.npy", raw, 1000 if lie else size, 0))
    path.write_bytes(zip_of_raw(entries))
    return path


def _raw_deflate(data: bytes) -> bytes:
    c = zlib.compressobj(6, zlib.DEFLATED, -15)
    return c.compress(data) + c.flush()


def npy_header_bomb_library(path: Path, claimed: int = 6 * 10**12) -> Path:
    """A library with one array whose .npy header claims ``claimed`` float64 elements (80 bytes follow).

    The index entry agrees with the header and carries the member's true
    SHA-256, so only the header-versus-data check can catch it.
    """
    head = io.BytesIO()
    np.lib.format.write_array_header_1_0(head, {"descr": "<f8", "fortran_order": False, "shape": (claimed,)})
    blob = head.getvalue() + bytes(80)
    member = "arrays/m0000/recording.times.npy"
    index = {member: {"dtype": "<f8", "shape": [claimed], "sha256": hashlib.sha256(blob).hexdigest()}}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("library.json", _document(index))
        zf.writestr(member, blob)
    path.write_bytes(buf.getvalue())
    return path


def deep_json(depth: int) -> str:
    """A JSON array nested ``depth`` levels deep."""
    return "[" * depth + "]" * depth


def deep_bvh(depth: int) -> str:
    """A BVH whose hierarchy is a chain of ``depth`` joints (every one well formed)."""
    lines = ["HIERARCHY", "ROOT Hips", "{", "OFFSET 0 0 0", "CHANNELS 6 Xposition Yposition Zposition "
             "Zrotation Yrotation Xrotation"]
    for k in range(depth):
        lines += [f"JOINT j{k}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Yrotation Xrotation"]
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * (depth + 1)
    lines += ["MOTION", "Frames: 1", "Frame Time: 0.01", " ".join(["0"] * (6 + 3 * depth))]
    return "\n".join(lines) + "\n"
