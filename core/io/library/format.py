"""The container: a ZIP file with one readable JSON document and .npy arrays.

Layout (see docs/library.md)::

    library.json                 metadata, schema_version, array index
    arrays/<motion-id>/<name>.npy  one numpy array each (allow_pickle=False)

The JSON document's ``"arrays"`` object maps each member name to its dtype,
shape and SHA-256 of the member bytes, so silent corruption of an array is
caught; the ZIP CRC-32 of ``library.json`` guards the document itself. Members
are written in a fixed order with a fixed timestamp, so the same library always
gives the same bytes.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import re
import struct
import zipfile
import zlib
from pathlib import Path
from typing import Mapping

import numpy as np

from core.errors import InputFormatError, LibraryError
from core.io.input_limits import check_json_depth

#: Value of the document's ``"format"`` field: says what the file is.
FORMAT_ID = "upg-puppetry-motion-library"
#: Name of the JSON member of a library file.
INDEX_NAME = "library.json"
#: dtypes an array member may have (little-endian float64 and bool).
ALLOWED_DTYPES = ("<f8", "|b1")
#: Refuse documents, members and files bigger than this (guards against zip bombs). Checked on the
#: sizes the container declares before anything is inflated, and again on the bytes actually
#: inflated (a container can lie about its sizes), so a refused file never fills memory.
#: A show library of a hundred one-minute takes with their angles and models is ~100 MB.
MAX_JSON_BYTES = 64 * 2**20
MAX_MEMBER_BYTES = 1 * 2**30
MAX_TOTAL_BYTES = 2 * 2**30
#: Most members (a motion has at most 4 arrays per recording or trajectory).
MAX_MEMBERS = 100_000
#: Deepest nesting of the JSON document (its free-form ``meta`` fields included).
MAX_JSON_DEPTH = 64

_MEMBER_RX = re.compile(r"^arrays/[A-Za-z0-9_.-]+/[A-Za-z0-9_.-]+\.npy$")
_FIXED_DATE = (1980, 1, 1, 0, 0, 0)
# Everything zipfile, zlib and numpy's .npy reader raise on damaged input.
_READ_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, EOFError, OSError, ValueError,
                NotImplementedError, RuntimeError, struct.error, KeyError, UnicodeDecodeError, OverflowError,
                IndexError, TypeError)


def sha256_hex(data: bytes) -> str:
    """SHA-256 of ``data`` as 64 lowercase hex digits."""
    return hashlib.sha256(data).hexdigest()


def array_to_npy(array: np.ndarray) -> bytes:
    """Serialise an array as .npy bytes (format 1.0, C order, no pickle)."""
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.ascontiguousarray(array), version=(1, 0), allow_pickle=False)
    return buf.getvalue()


def npy_to_array(data: bytes, where: str) -> np.ndarray:
    """Parse .npy bytes; ``LibraryError`` naming ``where`` if they are not a plain array.

    The header is read first and its shape x dtype size compared with the
    bytes that follow, so a header claiming 6x10^12 elements is refused
    before anything is allocated (numpy's reader would allocate first).
    """
    fp = io.BytesIO(data)
    try:
        version = np.lib.format.read_magic(fp)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(fp)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(fp)
        else:
            raise ValueError(f".npy format version {version[0]}.{version[1]} (1.0 and 2.0 are read)")
    except _READ_ERRORS as exc:
        raise LibraryError(f"{where}: not a valid .npy array ({exc})") from None
    if dtype.hasobject:
        raise LibraryError(f"{where}: not a valid .npy array (dtype {dtype} holds Python objects)")
    count = math.prod(shape)  # Python ints: no overflow on absurd shapes
    claimed, held = count * dtype.itemsize, len(data) - fp.tell()
    if claimed != held:
        raise LibraryError(f"{where}: .npy header claims shape {tuple(shape)} of {dtype.str} ({claimed} bytes) "
                           f"but the member holds {held} bytes of data")
    try:
        array = np.frombuffer(data, dtype=dtype, count=count, offset=fp.tell())
        return array.reshape(shape, order="F" if fortran else "C").copy()
    except ValueError as exc:  # e.g. zero elements of a 1 GB item: numpy refuses the shape itself
        raise LibraryError(f"{where}: not a valid .npy array ({exc})") from None


def _npy_expected(blob: bytes, dtype: str, shape: list[int]) -> np.ndarray | None:
    """The array if ``blob`` is exactly the .npy this module writes for ``dtype`` and ``shape``.

    Builds the expected header with numpy's own writer and compares bytes, which
    is much cheaper than parsing the header; anything else returns None and is
    read by the general (validating) reader.
    """
    head = io.BytesIO()
    np.lib.format.write_array_header_1_0(head, {"descr": dtype, "fortran_order": False, "shape": tuple(shape)})
    header = head.getvalue()
    n_bytes = math.prod(shape) * np.dtype(dtype).itemsize  # Python ints: no overflow on absurd shapes
    if not blob.startswith(header) or len(blob) != len(header) + n_bytes:
        return None
    return np.frombuffer(blob, dtype=dtype, offset=len(header)).reshape(shape).copy()


def pack(doc: Mapping, arrays: Mapping[str, np.ndarray], index_name: str = INDEX_NAME,
         compress: bool = True, raw_members: Mapping[str, bytes] | None = None) -> bytes:
    """Build container bytes from a JSON-safe document and named arrays.

    Parameters
    ----------
    doc : mapping
        JSON-safe document; an ``"arrays"`` index is added (any given is replaced).
    arrays : mapping of str to ndarray
        Member name (``arrays/<id>/<name>.npy``) -> array of an allowed dtype.
    index_name : str
        Name of the JSON member.
    compress : bool
        Deflate the members (level 6) or store them as they are.
    raw_members : mapping of str to bytes, optional
        Further members written after the arrays, always stored (sound files:
        their codecs do not deflate, and a stored member can be read in place).

    Raises
    ------
    LibraryError
        A value in ``doc`` is not JSON-safe (NaN, an object), or an array has
        a dtype outside :data:`ALLOWED_DTYPES` or a bad member name.
    """
    blobs: dict[str, bytes] = {}
    index: dict[str, dict] = {}
    for member in sorted(arrays):
        array = np.asarray(arrays[member])
        if not _MEMBER_RX.match(member):
            raise LibraryError(f"bad array member name {member!r}")
        if array.dtype.str not in ALLOWED_DTYPES:
            raise LibraryError(f"array {member!r}: dtype {array.dtype.str} is not one of {ALLOWED_DTYPES}")
        blob = array_to_npy(array)
        blobs[member] = blob
        index[member] = {"dtype": array.dtype.str, "shape": list(array.shape), "sha256": sha256_hex(blob)}
    full = dict(doc)
    full["arrays"] = index
    try:
        text = json.dumps(full, indent=1, ensure_ascii=False, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise LibraryError(f"metadata is not JSON-safe ({exc}); use numbers, strings, lists and dicts") from None
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as zf:
        for name, data in [(index_name, text.encode("utf-8"))] + list(blobs.items()):
            info = zipfile.ZipInfo(name, date_time=_FIXED_DATE)
            info.compress_type = method
            info.external_attr = 0o644 << 16
            zf.writestr(info, data, compresslevel=6 if compress else None)
        for name in sorted(raw_members or {}):
            info = zipfile.ZipInfo(name, date_time=_FIXED_DATE)
            info.compress_type = zipfile.ZIP_STORED
            info.external_attr = 0o644 << 16
            zf.writestr(info, raw_members[name])
    return out.getvalue()


def read_members(source: str | Path | bytes, label: str | None = None) -> dict[str, bytes]:
    """Read every member of a container (CRC-checked) into memory.

    Parameters
    ----------
    source : path or bytes
        The file (read in one go, so a concurrent replace cannot mix versions) or its bytes.
    label : str, optional
        Name used in messages (defaults to the path).

    Raises
    ------
    LibraryError
        The file is missing, not a ZIP container, truncated, or has damaged,
        duplicate or oversized members.
    """
    if isinstance(source, (bytes, bytearray)):
        data, label = bytes(source), label or "<bytes>"
    else:
        label = label or str(source)
        data = read_file(Path(source), label)
    if not data.startswith(b"PK"):
        raise LibraryError(f"{label}: not a motion library (not a ZIP container; first bytes {data[:8]!r})")
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            infos = zf.infolist()
            if len(infos) > MAX_MEMBERS:
                raise LibraryError(f"{label}: {len(infos)} members; at most {MAX_MEMBERS}")
            names = [i.filename for i in infos]
            if len(set(names)) != len(names):
                raise LibraryError(f"{label}: damaged container (duplicate member names)")
            for info in infos:
                limit = _member_limit(info.filename)
                if info.file_size > limit:
                    raise LibraryError(f"{label}: member {info.filename!r} claims {info.file_size} bytes inflated; "
                                       f"at most {limit}; refusing to unpack")
            if sum(i.file_size for i in infos) > MAX_TOTAL_BYTES:
                raise LibraryError(f"{label}: members claim more than {MAX_TOTAL_BYTES} bytes; refusing to unpack")
            members, total = {}, 0
            for info in infos:
                if info.flag_bits & 0x1:
                    raise LibraryError(f"{label}: member {info.filename!r} is encrypted")
                members[info.filename] = blob = _inflate(zf, info, label)
                total += len(blob)
                if total > MAX_TOTAL_BYTES:
                    raise LibraryError(f"{label}: members inflate to more than {MAX_TOTAL_BYTES} bytes")
    except LibraryError:
        raise
    except _READ_ERRORS as exc:
        raise LibraryError(f"{label}: damaged or truncated library file ({type(exc).__name__}: {exc})") from None
    return members


def read_file(path: Path, label: str) -> bytes:
    """The bytes of a container file (at most :data:`MAX_TOTAL_BYTES`); ``LibraryError`` naming ``label``."""
    # Read in one go (a concurrent atomic replace cannot mix two versions), after a size check.
    try:
        size = path.stat().st_size
        if size > MAX_TOTAL_BYTES:
            raise LibraryError(f"{label}: file is {size} bytes; a library holds at most {MAX_TOTAL_BYTES}")
        with open(path, "rb") as fh:
            data = fh.read(MAX_TOTAL_BYTES + 1)
    except FileNotFoundError:
        raise LibraryError(f"{label}: no such file") from None
    except OSError as exc:
        raise LibraryError(f"{label}: cannot read ({exc.strerror or exc})") from None
    if len(data) > MAX_TOTAL_BYTES:
        raise LibraryError(f"{label}: file is larger than {MAX_TOTAL_BYTES} bytes")
    return data


def _member_limit(name: str) -> int:
    return MAX_JSON_BYTES if name.endswith(".json") else MAX_MEMBER_BYTES


def _inflate(zf: zipfile.ZipFile, info: zipfile.ZipInfo, label: str) -> bytes:
    """A member's bytes, reading no more than its declared size (and its limit) plus one byte.

    Python's reader already stops at the declared size and then fails the
    CRC; the extra byte makes the limit hold even if that ever changes.
    """
    limit = min(info.file_size, _member_limit(info.filename))
    with zf.open(info) as fh:
        blob = fh.read(limit + 1)
    if len(blob) > limit:
        raise LibraryError(f"{label}: member {info.filename!r} inflates past its declared {info.file_size} bytes "
                           "(a forged container); refusing to unpack")
    if len(blob) != info.file_size:
        raise LibraryError(f"{label}: damaged container: member {info.filename!r} inflates to {len(blob)} bytes, "
                           f"its header says {info.file_size}")
    return blob


def parse_document(members: Mapping[str, bytes], label: str, index_name: str = INDEX_NAME) -> dict:
    """The JSON document of a container, parsed; ``LibraryError`` if absent or not a JSON object."""
    if index_name not in members:
        raise LibraryError(f"{label}: not a motion library (no {index_name} inside)")
    raw = members[index_name]
    if len(raw) > MAX_JSON_BYTES:
        raise LibraryError(f"{label}: {index_name} is larger than {MAX_JSON_BYTES} bytes")
    try:
        check_json_depth(raw, f"{label}: {index_name}", MAX_JSON_DEPTH)
    except InputFormatError as exc:
        raise LibraryError(str(exc)) from None
    try:
        doc = json.loads(raw.decode("utf-8"), parse_constant=_reject_constant)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise LibraryError(f"{label}: {index_name} is not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise LibraryError(f"{label}: {index_name} must hold a JSON object, got {type(doc).__name__}")
    return doc


def _reject_constant(name: str):
    # NaN/Infinity are not JSON; a file holding them was not written by us.
    raise ValueError(f"non-standard JSON constant {name}")


def decode_arrays(index: object, members: Mapping[str, bytes], label: str,
                  index_name: str = INDEX_NAME) -> dict[str, np.ndarray]:
    """Check the array index against the members and parse every array.

    Every member other than the JSON document must be indexed and every
    indexed member present; each member's SHA-256, dtype and shape must match
    its index entry.

    Returns
    -------
    dict of str to ndarray
        Member name -> array (read-only views are copied to writable arrays).
    """
    if not isinstance(index, dict):
        raise LibraryError(f"{label}: field 'arrays' must be an object")
    extra = sorted(set(members) - set(index) - {index_name})
    if extra:
        raise LibraryError(f"{label}: member {extra[0]!r} is not in the array index")
    arrays: dict[str, np.ndarray] = {}
    for member, entry in index.items():
        where = f"{label}: array {member!r}"
        if not _MEMBER_RX.match(member):
            raise LibraryError(f"{where}: bad member name")
        if member not in members:
            raise LibraryError(f"{where}: member missing from the file")
        if not isinstance(entry, dict):
            raise LibraryError(f"{where}: index entry must be an object")
        dtype, shape, digest = entry.get("dtype"), entry.get("shape"), entry.get("sha256")
        if dtype not in ALLOWED_DTYPES:
            raise LibraryError(f"{where}: field 'dtype' must be one of {ALLOWED_DTYPES}, got {dtype!r}")
        if (not isinstance(shape, list) or
                not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in shape)):
            raise LibraryError(f"{where}: field 'shape' must be a list of non-negative integers, got {shape!r}")
        if not isinstance(digest, str):
            raise LibraryError(f"{where}: field 'sha256' must be a string")
        blob = members[member]
        if sha256_hex(blob) != digest:
            raise LibraryError(f"{where}: checksum mismatch (the data is corrupt)")
        array = _npy_expected(blob, dtype, shape)
        if array is None:
            array = npy_to_array(blob, where)
        if array.dtype.str != dtype or list(array.shape) != shape:
            raise LibraryError(f"{where}: holds {array.dtype.str} {list(array.shape)}, index says {dtype} {shape}")
        arrays[member] = array
    return arrays
