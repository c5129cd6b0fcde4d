"""Damaged library files: the loader raises LibraryError (never anything else) and loads nothing partly.

Mutants of a real library file: truncations, flipped bytes, edited metadata
(fields deleted or given values of the wrong type, re-zipped with valid CRCs
so that the validator, not the checksum, must catch them), renamed, missing
and extra members, foreign files.
"""

from __future__ import annotations

import copy
import io
import json
import zipfile
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.errors import LibraryError
from core.io.library import Library, decode_bytes
from core.io.msr import read_msr
from tests.test_library_support import assert_libraries_equal, rich_library

# Subtrees whose content is free-form JSON (any value is acceptable there).
FREE_FORM = {"meta", "optimiser_settings"}
# Fields that may be null.
NULLABLE = {"robot_profile", "optimiser", "seed", "recording", "model", "orientations"}
WRONG_VALUES = [None, 0, 2.5, True, "text", [], {}, [1, 2], {"a": 1}]


@pytest.fixture(scope="module")
def original(msr_files):
    """A real library (MSR recording, trajectories, models, BVH-like clip) as bytes and as loaded."""
    lib = rich_library([read_msr(msr_files[5])], seed=4)
    data = lib.to_bytes()
    return data, decode_bytes(data)


def _members(data: bytes) -> list[tuple[zipfile.ZipInfo, bytes]]:
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        return [(info, zf.read(info)) for info in zf.infolist()]


def _rezip(members: list[tuple[str, bytes]]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as zf:
        for name, blob in members:
            zf.writestr(name, blob)
    return buf.getvalue()


def _with_document(data: bytes, doc: object) -> bytes:
    members = [(i.filename, b) for i, b in _members(data)]
    text = json.dumps(doc, allow_nan=True).encode()
    return _rezip([(n, text if n == "library.json" else b) for n, b in members])


def _load_outcome(data: bytes, reference) -> str:
    """'error' for LibraryError, 'loaded' for a whole, self-consistent load; anything else fails the test."""
    try:
        motions = decode_bytes(data, label="mutant")
    except LibraryError as exc:
        assert str(exc).startswith("mutant"), f"message does not name the file: {exc}"
        return "error"
    # Loaded: it must be a complete library that saves and reloads identically.
    lib = Library(motions)
    assert_libraries_equal(lib, Library(decode_bytes(lib.to_bytes())))
    assert len(lib) == len(reference)
    return "loaded"


def _paths(node, prefix=()):
    """Every (path, value) in a JSON tree, depth first."""
    yield prefix, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


def _set(doc, path, value, delete=False):
    node = doc
    for key in path[:-1]:
        node = node[key]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value


def _json_type(v) -> str:
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, (int, float)):
        return "number"
    return type(v).__name__


def _may_load(path: tuple, value, delete: bool, was) -> bool:
    """Whether a valid library can result (free-form data, nulls where allowed, the lenient model reader)."""
    keys = [k for k in path if isinstance(k, str)]
    if was is None and not delete:
        return True  # a null field given a value: of the right type, it is valid
    if any(k in FREE_FORM for k in keys):
        return True
    if "model" in keys[:-1]:
        return delete  # LearnedMotion.from_dict has defaults for some fields, but no wrong types pass
    if "metrics" in keys:
        return delete or value is None or _json_type(value) == "number"
    if ("tags" in keys or "canonical" in keys) and delete:
        return True
    return (not delete) and value is None and bool(keys) and keys[-1] in NULLABLE and not isinstance(path[-1], int)


def test_truncated_files_are_rejected(original):
    data, reference = original
    rng = np.random.default_rng(0)
    for cut in sorted(set(rng.integers(0, len(data), 150).tolist())) + [0, 1, 4, len(data) - 1]:
        assert _load_outcome(data[:cut], reference) == "error", f"truncated at {cut} loaded"


def test_flipped_bytes_never_load_wrong_data(original):
    data, reference = original
    rng = np.random.default_rng(1)
    outcomes = {"error": 0, "loaded": 0}
    for _ in range(250):
        pos = int(rng.integers(0, len(data)))
        mutant = bytearray(data)
        mutant[pos] ^= int(rng.integers(1, 256))
        try:
            motions = decode_bytes(bytes(mutant), label="mutant")
        except LibraryError:
            outcomes["error"] += 1
            continue
        # A flip in a byte nobody reads (a zip timestamp) may load, but then exactly the original.
        assert_libraries_equal(Library(motions), Library(reference))
        outcomes["loaded"] += 1
    assert outcomes["error"] > 200, outcomes


def test_edited_metadata_is_validated(original):
    data, reference = original
    doc = json.loads(dict((i.filename, b) for i, b in _members(data))["library.json"])
    paths = [(p, v) for p, v in _paths(doc) if p]
    rng = np.random.default_rng(2)
    mutations = []
    for path, value in paths:
        if isinstance(path[-1], str):
            mutations.append((path, None, True, value))
        for wrong in WRONG_VALUES:
            if _json_type(wrong) != _json_type(value):
                mutations.append((path, wrong, False, value))
    picked = [mutations[i] for i in rng.choice(len(mutations), size=min(500, len(mutations)), replace=False)]
    must_fail = 0
    for path, value, delete, was in picked:
        mutant_doc = copy.deepcopy(doc)
        _set(mutant_doc, path, value, delete)
        outcome = _load_outcome(_with_document(data, mutant_doc), reference)
        if not _may_load(path, value, delete, was):
            must_fail += 1
            assert outcome == "error", f"{'deleting' if delete else f'setting {value!r} at'} {path} loaded"
    assert must_fail > 200


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                    HealthCheck.too_slow])
@given(st.data())
def test_arbitrary_json_values_never_crash_the_loader(original, data):
    raw, reference = original
    doc = json.loads(dict((i.filename, b) for i, b in _members(raw))["library.json"])
    paths = [p for p, _ in _paths(doc) if p]
    path = data.draw(st.sampled_from(paths))
    value = data.draw(st.recursive(
        st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats() | st.text(max_size=8),
        lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
        max_leaves=12))
    _set(doc, path, value)
    _load_outcome(_with_document(raw, doc), reference)


def test_member_damage_is_rejected(original):
    data, reference = original
    members = [(i.filename, b) for i, b in _members(data)]
    arrays = [n for n, _ in members if n != "library.json"]
    cases = {
        "renamed array": [(n.replace(".npy", "x.npy") if n == arrays[0] else n, b) for n, b in members],
        "missing array": [(n, b) for n, b in members if n != arrays[1]],
        "extra member": members + [("arrays/m0000/extra.npy", members[1][1])],
        "no library.json": [(n, b) for n, b in members if n != "library.json"],
        "library.json renamed": [("Library.json" if n == "library.json" else n, b) for n, b in members],
        "swapped arrays": [(n, dict(members)[arrays[1]] if n == arrays[0] else dict(members)[arrays[0]]
                            if n == arrays[1] else b) for n, b in members],
        "pickled array": [(n, _pickled_npy() if n == arrays[0] else b) for n, b in members],
    }
    for what, mutant in cases.items():
        assert _load_outcome(_rezip(mutant), reference) == "error", what


def _pickled_npy() -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.array([{"evil": 1}], dtype=object), allow_pickle=True)
    return buf.getvalue()


@pytest.mark.parametrize("content", [
    b"", b"\x89PNG\r\n\x1a\n" + bytes(64), b"PK\x03\x04garbage", b'{"format": "upg-puppetry-motion-library"}',
    "not a library at all \u00e9".encode(), bytes(range(256)) * 4,
])
def test_foreign_files_are_rejected(tmp_path, content):
    path = tmp_path / "foreign.upglib"
    path.write_bytes(content)
    current = Library()
    with pytest.raises(LibraryError, match="foreign.upglib"):
        current = Library.load(path)
    assert len(current) == 0


def test_foreign_zip_and_json_documents_are_rejected(original):
    data, reference = original
    assert _load_outcome(_rezip([("readme.txt", b"hello")]), reference) == "error"
    for doc in ([], "x", None, {"format": "something-else", "schema_version": 1},
                {"format": "upg-puppetry-motion-library", "schema_version": "1", "motions": []},
                {"format": "upg-puppetry-motion-library", "schema_version": 99, "motions": []}):
        assert _load_outcome(_with_document(data, doc), reference) == "error", doc
    bad_json = _rezip([(n, b"{not json" if n == "library.json" else b) for n, b in
                       [(i.filename, b) for i, b in _members(data)]])
    assert _load_outcome(bad_json, reference) == "error"


# --- hostile containers (issue 15, item 5): limits hold before anything is allocated ----------------------

def _npy_with_header(header: dict, payload: bytes) -> bytes:
    head = io.BytesIO()
    np.lib.format.write_array_header_1_0(head, header)
    return head.getvalue() + payload


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(shape=st.lists(st.integers(0, 10**13), min_size=0, max_size=4),
       descr=st.sampled_from(["<f8", "|b1", "<f4", "<i8", "|V1000000000", "|O", "<U1000000"]),
       fortran=st.booleans(), payload=st.binary(max_size=64), index_agrees=st.booleans())
def test_npy_headers_are_checked_before_any_allocation(original, shape, descr, fortran, payload, index_agrees):
    """A member's .npy header can claim any shape and dtype; the loader compares the claim with the bytes."""
    import hashlib

    data, reference = original
    members = [(i.filename, b) for i, b in _members(data)]
    doc = json.loads(dict(members)["library.json"])
    target = sorted(doc["arrays"])[0]
    try:
        blob = _npy_with_header({"descr": descr, "fortran_order": fortran, "shape": tuple(shape)}, payload)
    except (ValueError, TypeError):
        return
    entry = doc["arrays"][target]
    entry["sha256"] = hashlib.sha256(blob).hexdigest()
    if index_agrees:
        entry["dtype"], entry["shape"] = descr, list(shape)
    mutant = [(n, json.dumps(doc).encode() if n == "library.json" else blob if n == target else b)
              for n, b in members]
    assert _load_outcome(_rezip(mutant), reference) == "error"


def test_containers_that_lie_about_sizes_are_rejected(original):
    from tests.hostile_support import zip_of_raw

    data, reference = original
    members = [(i.filename, b) for i, b in _members(data)]
    for declared in (lambda n: n // 2, lambda n: n - 1, lambda n: n + 1, lambda n: 0, lambda n: 2**31):
        raw = []
        for name, blob in members:
            c = zlib.compressobj(6, zlib.DEFLATED, -15)
            packed = c.compress(blob) + c.flush()
            size = declared(len(blob)) if name != "library.json" else len(blob)
            raw.append((name, packed, size, zlib.crc32(blob)))
        assert _load_outcome(zip_of_raw(raw), reference) == "error"


def test_deeply_nested_documents_are_rejected(original):
    data, reference = original
    doc = json.loads(dict((i.filename, b) for i, b in _members(data))["library.json"])
    members = [(i.filename, b) for i, b in _members(data)]
    doc["motions"][0]["notes"] = "[[[[" * 100  # brackets inside strings do not count
    doc["motions"][0]["optimiser_settings"] = {"deep": "PLACEHOLDER"}
    for depth, fails in ((40, False), (65, True), (1000, True), (200_000, True)):
        text = json.dumps(doc).replace('"PLACEHOLDER"', "[" * depth + "]" * depth)
        mutant = _rezip([(n, text.encode() if n == "library.json" else b) for n, b in members])
        assert (_load_outcome(mutant, reference) == "error") == fails, depth
