"""Hostile files give a clear error and exit code 2 from the CLI, never a traceback (issue 15, item 5).

One test per failure found by the tester, each of which escaped as a
traceback or filled memory before: a binary motion file (UnicodeDecodeError),
JSON nested 200,000 deep and a BVH nested 20,000 deep (RecursionError), an
``.npy`` header claiming 6x10^12 elements (MemoryError), and a ZIP bomb that
inflates to 3 GiB (refused only after inflating it: 6.4 GB peak). Then the
same limits on the other parsers (MSR, skeleton and angle CSV, robot profile
TOML). Commands run in-process through ``core.cli.main`` (what ``python -m
core`` calls), except where memory or a hang must be observed from outside.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from core.cli import main
from core.io import input_limits
from core.io.library import Library, Motion
from tests.hostile_support import deep_bvh, deep_json, npy_header_bomb_library, zip_bomb_library

REPO = Path(__file__).resolve().parent.parent


def run_cli(capsys, *args) -> tuple[int, str]:
    code = main([str(a) for a in args])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


def sparse_file(path: Path, size: int) -> Path:
    """A file of ``size`` bytes that takes no disk space (a hole)."""
    with open(path, "wb") as fh:
        fh.truncate(size)
    return path


def test_binary_motion_file(tmp_path, capsys):
    path = tmp_path / "photo.json"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 8)
    code, err = run_cli(capsys, "play", path, "--sink", "mujoco", "--seconds", "1")
    assert code == 2 and f"{path}, line 1: not a learned-motion JSON file: byte 0x89 at offset 0" in err


def test_json_nested_200000_deep(tmp_path, capsys):
    path = tmp_path / "deep.json"
    path.write_text('{"schema_version": 1,\n"joints": ' + deep_json(200_000) + "}")
    code, err = run_cli(capsys, "play", path, "--sink", "mujoco", "--seconds", "1")
    assert code == 2 and f"{path}, line 2: JSON nested more than 64 levels deep" in err
    # The same file offered to a library.
    code, err = run_cli(capsys, "library", tmp_path / "lib.upglib", "add", path)
    assert code == 2 and f"{path}, line 2: JSON nested more than 64 levels deep" in err


def test_bvh_nested_20000_deep(tmp_path, capsys):
    path = tmp_path / "deep.bvh"
    path.write_text(deep_bvh(20_000))
    out = tmp_path / "angles.csv"
    code, err = run_cli(capsys, "angles", path, "-o", out)
    # the 128th JOINT line: 5 header lines, then 4 lines per joint
    assert code == 2 and f"{path}, line {6 + 4 * 127}: hierarchy nested more than 128 joints deep" in err
    assert not out.exists()
    code, err = run_cli(capsys, "train", path, "-o", tmp_path / "m.json")
    assert code == 2 and "hierarchy nested more than 128 joints deep" in err
    shallow = tmp_path / "chain.bvh"  # a chain of 100 still reads (real skeletons are 10-20 deep)
    shallow.write_text(deep_bvh(100))
    from core.io.bvh import read_bvh_data

    assert len(read_bvh_data(shallow).joints) == 102


def test_npy_header_claiming_6e12_elements(tmp_path, capsys):
    path = npy_header_bomb_library(tmp_path / "bomb.upglib")
    code, err = run_cli(capsys, "library", path, "check")
    assert code == 2
    assert (f"{path}: array 'arrays/m0000/recording.times.npy': .npy header claims shape (6000000000000,) "
            "of <f8 (48000000000000 bytes) but the member holds 80 bytes") in err


def _peak_rss_kib(*args: str) -> tuple[int, int, str]:
    """Run ``library ARGS`` in a fresh interpreter; (exit code, its peak RSS in KiB, stderr).

    ``core.cli.library.main`` is the ``library`` command without the imports of every other
    command (the same parser and actions as ``python -m core library``).
    """
    code = ("import resource, sys\nfrom core.cli.library import main\nrc = main(sys.argv[1:])\n"
            "print(rc, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-c", code, *args], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=300)
    rc, peak = proc.stderr.strip().splitlines()[-1].split()
    return int(rc), int(peak), proc.stderr


def test_zip_bomb_is_refused_before_it_is_inflated(tmp_path):
    """A 20 MB library whose member inflates to 3 GiB: refused with a small peak memory (it was 6.4 GB)."""
    good = tmp_path / "good.upglib"
    Library([Motion("x", notes="small")]).save(good)
    rc, baseline, _ = _peak_rss_kib(str(good), "check")
    assert rc == 0
    cases = {
        "one member": (dict(), "member 'arrays/m0000/bomb0.npy' claims 3221225719 bytes inflated; at most 1073741824"),
        "three members under the per-member limit": (dict(members=3, inflated=int(2.7 * 2**30)),
                                                     f"members claim more than {2 * 2**30} bytes"),
        "sizes that lie": (dict(lie=True), "damaged or truncated library file"),
    }
    for what, (kwargs, message) in cases.items():
        bomb = zip_bomb_library(tmp_path / "bomb.upglib", **kwargs)
        rc, peak, err = _peak_rss_kib(str(bomb), "check")
        assert rc == 2 and f"error: {bomb}: {message}" in err, (what, err)
        assert "Traceback" not in err, (what, err)
        # the bomb file itself (20-60 MB) is read once; nothing is inflated past a member's declared size
        assert peak - baseline < 160 * 1024, f"{what}: peak {peak} KiB, baseline {baseline} KiB"


def test_oversized_files_are_refused_before_reading(tmp_path, capsys):
    cases = [
        ("take.txt", input_limits.MAX_MSR_BYTES, ["angles", "{}", "--format", "msr", "-o", "out.csv"],
         "MSR skeleton file"),
        ("take.csv", input_limits.MAX_CSV_BYTES, ["angles", "{}", "-o", "out.csv"], "CSV file"),
        ("take.bvh", input_limits.MAX_BVH_BYTES, ["angles", "{}", "-o", "out.csv"], "BVH file"),
        ("huge.json", input_limits.MAX_MOTION_JSON_BYTES, ["play", "{}", "--sink", "mujoco"], "learned-motion JSON"),
        ("robot.toml", input_limits.MAX_PROFILE_BYTES, ["angles", "demo://", "--robot", "{}", "-o", "o.csv"],
         "robot profile"),
    ]
    for name, limit, argv, what in cases:
        path = sparse_file(tmp_path / name, limit + 1)
        code, err = run_cli(capsys, *[a.replace("{}", str(path)) for a in argv])
        assert code == 2 and f"{path}: {what}" in err and f"at most {limit} are read" in err, (name, err)


def test_a_device_that_never_ends_is_not_read_to_the_end(capsys):
    code, err = run_cli(capsys, "play", "/dev/zero", "--sink", "mujoco")
    assert code == 2 and "/dev/zero: learned-motion JSON file is larger than" in err


def test_robot_profile_hostile_files(tmp_path, capsys):
    deep = tmp_path / "deep.toml"
    deep.write_text("[robot]\nname = 'x'\nnested = " + "[" * 100_000 + "]" * 100_000 + "\n")
    code, err = run_cli(capsys, "angles", "demo://", "--robot", deep, "-o", tmp_path / "o.csv")
    assert code == 2 and f"{deep}, line 3: TOML nested more than 16 levels deep" in err
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"[robot]\n\xff\xfe\x00")
    code, err = run_cli(capsys, "angles", "demo://", "--robot", binary, "-o", tmp_path / "o.csv")
    assert code == 2 and f"{binary}, line 2: not a robot profile (TOML): byte 0xff" in err
    digits = tmp_path / "digits.toml"
    digits.write_text("[robot]\nbaudrate = " + "9" * 5000 + "\n")
    code, err = run_cli(capsys, "angles", "demo://", "--robot", digits, "-o", tmp_path / "o.csv")
    assert code == 2 and f"{digits}: not valid TOML" in err


def test_numbers_too_long_to_convert(tmp_path, capsys):
    motion = tmp_path / "digits.json"
    motion.write_text('{"schema_version": 1, "omega": ' + "1" * 5000 + "}")
    code, err = run_cli(capsys, "play", motion, "--sink", "mujoco")
    assert code == 2 and f"{motion}: not a learned-motion JSON file" in err
    bvh = tmp_path / "channels.bvh"
    bvh.write_text(deep_bvh(1).replace("CHANNELS 3", "CHANNELS " + "3" * 5000))
    code, err = run_cli(capsys, "angles", bvh, "-o", tmp_path / "o.csv")
    assert code == 2 and f"{bvh}, line 9: CHANNELS of 'j0'" in err and "at most 6" in err
    frames = tmp_path / "frames.bvh"
    frames.write_text(deep_bvh(1).replace("Frames: 1", "Frames: " + "1" * 5000))
    code, err = run_cli(capsys, "angles", frames, "-o", tmp_path / "o.csv")
    assert code == 2 and "'Frames:' needs a positive whole number" in err


def test_unreadable_files_name_themselves(tmp_path, capsys):
    folder = tmp_path / "take.txt"
    folder.mkdir()
    code, err = run_cli(capsys, "angles", folder, "--format", "msr", "-o", tmp_path / "o.csv")
    assert code == 2 and f"{folder}: not a regular file" in err
    code, err = run_cli(capsys, "play", folder, "--sink", "mujoco")
    assert code == 2 and f"{folder}: is a folder, not a learned-motion JSON file" in err
    binary_csv = tmp_path / "take.csv"
    binary_csv.write_bytes(b"time,a_x\n0,\xff\n")
    code, err = run_cli(capsys, "angles", binary_csv, "-o", tmp_path / "o.csv")
    assert code == 2 and f"{binary_csv}, line 2: not a CSV file: byte 0xff" in err
    binary_msr = tmp_path / "binary_skeleton3D.txt"
    binary_msr.write_bytes(b"0 0 0 0\n\xff\n")
    code, err = run_cli(capsys, "angles", binary_msr, "--format", "msr", "-o", tmp_path / "o.csv")
    assert code == 2 and f"{binary_msr}, line 2: not an MSR skeleton text file" in err


def test_library_json_member_nested_deep(tmp_path, capsys):
    import io
    import zipfile

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("library.json", '{"format": "upg-puppetry-motion-library",\n"meta": ' + deep_json(200_000) + "}")
    path = tmp_path / "deep.upglib"
    path.write_bytes(buf.getvalue())
    code, err = run_cli(capsys, "library", path, "check")
    assert code == 2 and f"{path}: library.json, line 2: JSON nested more than 64 levels deep" in err


def test_autosave_header_nested_deep_is_skipped(tmp_path, capsys):
    session = tmp_path / "autosave" / "rec-20260101T000000Z-0000"
    session.mkdir(parents=True)
    (session / "header.json").write_text(deep_json(200_000))
    code, err = run_cli(capsys, "library", tmp_path / "lib.upglib", "recover", tmp_path / "autosave")
    assert code == 0
    assert not (tmp_path / "lib.upglib").exists()


def test_motion_json_with_a_valid_model_still_plays_through_load(tmp_path, bioloid):
    """The checks do not refuse what the project writes."""
    from core.cli.play import load_motion
    from tests.test_motion_limits import wave

    path = tmp_path / "wave.json"
    path.write_text(json.dumps(wave()))
    assert load_motion(str(path), bioloid).joint_names == ("r_shoulder_pitch", "r_elbow")
