"""Fuzzing every parser: arbitrary bytes give the parser's own error type, never another exception.

Readers and their error types: learned-motion JSON (``InputFormatError``),
MSR, BVH, skeleton and angle CSV (``InputFormatError``), robot profiles
(``ProfileError``). Mutations start from valid files so the fuzzer reaches
deep into each grammar; the motion bounds (core/upg/limits.py) are fuzzed
with extreme numbers, and every motion that is accepted must step finitely.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.errors import InputFormatError, ProfileError
from core.io.bvh import read_bvh
from core.io.motion_json import read_motion_json
from core.io.msr import read_msr
from core.io.skeleton_csv import read_skeleton_csv
from core.io.trajectory_csv import read_trajectory_csv
from core.robot import ROBOTS_DIR, load_profile
from core.upg.model import LearnedMotion
from core.upg.player import MotionPlayer
from tests.hostile_support import deep_bvh
from tests.test_motion_limits import wave

FUZZ = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

MSR_TEXT = "".join(f"{0.1 * j:.3f} {0.2:.3f} {2.5:.3f} 0\n" for j in range(20)) * 2
CSV_TEXT = "# upg-puppetry skeleton csv v1\ntime,a_x,a_y,a_z,b_x,b_y,b_z\n0,0,1,2,3,4,5\n0.1,,,,3,4,5\n"
ANGLES_TEXT = "time,r_elbow,r_shoulder_pitch\n0,10,20\n0.033,,21\n"
SEEDS = {
    "json": json.dumps(wave()).encode(),
    "msr": MSR_TEXT.encode(),
    "bvh": deep_bvh(3).encode(),
    "csv": CSV_TEXT.encode(),
    "angles": ANGLES_TEXT.encode(),
    "toml": (ROBOTS_DIR / "bioloid.toml").read_bytes(),
}
READERS = {
    "json": (read_motion_json, InputFormatError),
    "msr": (read_msr, InputFormatError),
    "bvh": (read_bvh, InputFormatError),
    "csv": (read_skeleton_csv, InputFormatError),
    "angles": (read_trajectory_csv, InputFormatError),
    "toml": (load_profile, ProfileError),
}
SUFFIX = {"json": ".json", "msr": ".txt", "bvh": ".bvh", "csv": ".csv", "angles": ".csv", "toml": ".toml"}
HOSTILE_PIECES = [b"[" * 3000, b"{" * 3000, b"\xff\xfe", b"\x00", b"9" * 5000, b"1e-300", b"1e308", b"NaN",
                  b"-Infinity", b"\r", b"\n" * 3, b'"', b"JOINT x\n{\n" * 200, b"}", b"CHANNELS 99", b"[[joints]]"]


def mutate(data: bytes, draw) -> bytes:
    """Splice, cut, flip or insert hostile pieces at fuzzer-chosen places."""
    out = bytearray(data)
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["insert", "cut", "flip", "truncate", "replace"]))
        pos = draw(st.integers(0, len(out)))
        if kind == "insert":
            out[pos:pos] = draw(st.sampled_from(HOSTILE_PIECES) | st.binary(max_size=16))
        elif kind == "cut":
            del out[pos:pos + draw(st.integers(1, 64))]
        elif kind == "flip" and out:
            out[min(pos, len(out) - 1)] ^= draw(st.integers(1, 255))
        elif kind == "truncate":
            del out[pos:]
        else:
            out[pos:pos + 8] = draw(st.binary(min_size=1, max_size=8))
    return bytes(out)


@pytest.mark.parametrize("fmt", sorted(READERS))
@FUZZ
@given(data=st.data())
def test_mutated_files_raise_only_the_readers_error(tmp_path, fmt, data):
    reader, error = READERS[fmt]
    path = tmp_path / f"fuzz{SUFFIX[fmt]}"
    path.write_bytes(mutate(SEEDS[fmt], data.draw))
    try:
        reader(path)
    except error as exc:
        assert str(path) in str(exc), f"message does not name the file: {exc}"


@pytest.mark.parametrize("fmt", sorted(READERS))
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(blob=st.binary(max_size=512))
def test_arbitrary_bytes_raise_only_the_readers_error(tmp_path, fmt, blob):
    reader, error = READERS[fmt]
    path = tmp_path / f"fuzz{SUFFIX[fmt]}"
    path.write_bytes(blob)
    try:
        reader(path)
    except error:
        pass


EXTREME = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(
    [0.0, -0.0, 1e-300, 5e-324, 1e-12, 1e300, -1e300, 1e6, 2**63, 10**30, True, None, "1", [], {}]))
NUMERIC_FIELDS = ["omega", "duration", "dt", "joints.0.discrete.y0", "joints.0.discrete.b", "joints.0.discrete.d",
                  "joints.1.rhythmic.a", "joints.1.rhythmic.c", "joints.0.discrete.goals.1",
                  "joints.0.discrete.goal_times.1", "joints.1.rhythmic.amp_times.2",
                  "joints.1.rhythmic.freq_ratio.1", "joints.1.rhythmic.phase.0", "joints.0.rhythmic.amplitudes.0.1"]


def _set(node, path: str, value) -> None:
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node[k]
    last = keys[-1]
    node[int(last) if last.isdigit() else last] = value


@settings(max_examples=150, deadline=None)
@given(changes=st.lists(st.tuples(st.sampled_from(NUMERIC_FIELDS), EXTREME), min_size=1, max_size=4))
def test_extreme_numbers_are_refused_or_play_finitely(changes):
    data = wave()
    for path, value in changes:
        _set(data, path, value)
    try:
        motion = LearnedMotion.from_dict(data)
    except (ValueError, TypeError):
        return
    # Accepted: within the bounds, so every tick is cheap and finite at the GUI's fastest tempo.
    player = MotionPlayer(motion)
    player.set_tempo(2.0, smooth=False)
    for _ in range(30):
        out = player.step(0.01)
        assert np.all(np.isfinite(out)) and np.all(np.abs(out) < 1e5)
    assert math.isfinite(player.time)
