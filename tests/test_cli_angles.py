"""``python -m core angles`` and ``python -m core bench capture`` as real subprocesses."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from core.robot import load_profile
from core.trajectory import HUMAN_ANGLES
from core.upg.model import LearnedMotion

REPO = Path(__file__).resolve().parent.parent


def run_core(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "core", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout)


def read_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].startswith("#")]
    return rows[0], rows[1:]


def test_msr_file_to_bioloid_csv(msr_files: list[Path], tmp_path: Path) -> None:
    src = next(p for p in msr_files if p.name.startswith("a01_s01_e01"))
    out = tmp_path / "out.csv"
    proc = run_core("angles", str(src), "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    header, rows = read_rows(out)
    assert header == ["time", *load_profile("bioloid").joint_names]
    n_lines = len(src.read_text().split())
    assert len(rows) == n_lines // 4 // 20
    times = [float(r[0]) for r in rows]
    assert times[0] == 0.0 and times[1] == pytest.approx(1 / 15)
    assert all(math.isfinite(float(v)) for r in rows for v in r)  # no lost frames in this file
    # One summary line: frames, duration, lost/repaired, joints.
    summary = proc.stdout.strip().splitlines()
    assert len(summary) == 1 and f"{len(rows)} frames" in summary[0] and "0 lost" in summary[0]
    assert "18 bioloid joints" in summary[0]


def test_clip_with_a_long_loss_writes_empty_cells(msr_files: list[Path], tmp_path: Path) -> None:
    src = next(p for p in msr_files if p.name.startswith("a07_s04_e01"))  # 36 lost frames
    out = tmp_path / "lost.csv"
    proc = run_core("angles", str(src), "--format", "msr", "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    header, rows = read_rows(out)
    c = header.index("r_shoulder_pitch")
    assert sum(1 for r in rows if r[c] == "") >= 30
    assert all(r[header.index("r_knee")] != "" for r in rows)  # undriven joints hold their rest pose
    assert "36 lost" in proc.stdout


def test_demo_input_and_human_columns(tmp_path: Path) -> None:
    out = tmp_path / "demo.csv"
    proc = run_core("angles", "demo://?seconds=4&seed=2", "--human", "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    header, rows = read_rows(out)
    assert header == ["time", *HUMAN_ANGLES]
    assert len(rows) == 120
    assert all(r[header.index("head_yaw")] == "" for r in rows)  # the Kinect layout has no head orientation


def test_bvh_input_gives_head_yaw(tmp_path: Path) -> None:
    from tests.test_capture_bvh import FRAMES, write_known_bvh

    src = tmp_path / "known.bvh"
    write_known_bvh(src)
    out = tmp_path / "bvh.csv"
    proc = run_core("angles", str(src), "--human", "--no-smooth", "--cutoff", "3", "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    header, rows = read_rows(out)
    assert len(rows) == len(FRAMES)
    yaw = [float(r[header.index("head_yaw")]) for r in rows]
    assert yaw == pytest.approx([f[2] for f in FRAMES], abs=1.0)
    proc = run_core("angles", str(src), "--cutoff", "-1", "-o", str(out))
    assert proc.returncode != 0 and "--cutoff" in proc.stderr
    proc = run_core("angles", str(src), "-o", str(tmp_path / "angles.json"))     # CSV text in a .json file
    assert proc.returncode == 2 and "name the output OUT.csv" in proc.stderr
    assert not (tmp_path / "angles.json").exists()


def test_missing_file_fails_naming_it(tmp_path: Path) -> None:
    missing = tmp_path / "nope_skeleton3D.txt"
    proc = run_core("angles", str(missing), "-o", str(tmp_path / "x.csv"))
    assert proc.returncode != 0
    assert str(missing) in proc.stderr and "not found" in proc.stderr
    assert not (tmp_path / "x.csv").exists()


def test_malformed_file_fails_naming_file_and_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad_skeleton3D.txt"
    bad.write_text("0.1 0.2 2.5 0\n" * 19 + "0.1 oops 2.5 0\n")
    proc = run_core("angles", str(bad), "--format", "msr", "-o", str(tmp_path / "x.csv"))
    assert proc.returncode != 0
    assert str(bad) in proc.stderr and "line 20" in proc.stderr
    assert not (tmp_path / "x.csv").exists()


def test_bad_robot_profile_fails_with_a_message(tmp_path: Path) -> None:
    proc = run_core("angles", "demo://?seconds=1", "--robot", "no_such_robot", "-o", str(tmp_path / "x.csv"))
    assert proc.returncode != 0 and "no_such_robot" in proc.stderr


def test_help_works() -> None:
    proc = run_core("angles", "--help")
    assert proc.returncode == 0 and "--robot" in proc.stdout and "INPUT" in proc.stdout


@pytest.mark.parametrize("topic", ["capture", "learn", "recognize", "sound"])
def test_a_bench_json_output_in_a_missing_folder_is_refused_before_the_run(tmp_path: Path, topic: str) -> None:
    out = tmp_path / "nowhere" / "figures.json"
    args = [str(tmp_path)] if topic in ("capture", "learn", "recognize") else []
    proc = run_core("bench", topic, *args, "--json", str(out))
    assert proc.returncode == 2 and f"--json {out}: the folder" in proc.stderr, proc.stdout + proc.stderr
    assert proc.stdout == ""        # nothing ran


def test_bench_capture_reports_artefacts_speed_and_json(msr_files: list[Path], tmp_path: Path) -> None:
    folders = []
    for name, files in (("few", msr_files[:3]), ("more", msr_files[3:5])):
        folder = tmp_path / name
        folder.mkdir()
        for p in files:
            (folder / p.name).symlink_to(p)
        folders.append(str(folder))
    out = tmp_path / "bench.json"
    proc = run_core("bench", "capture", *folders, "--min-seconds", "0.05", "--live-frames", "200", "--json", str(out))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    text = proc.stdout
    assert "3 files" in text and "frames/s" in text and "artefact frames" in text
    assert "median" in text and "p99" in text and " us" in text
    report = json.loads(out.read_text())
    assert [f["path"] for f in report["folders"]] == folders
    for row, n in zip(report["folders"], (3, 2)):
        assert set(row) == {"path", "clips", "frames", "artefact_frames", "clips_with_artefacts", "max_jump_deg",
                            "direction_error_median_deg", "direction_error_p95_deg"}
        assert row["clips"] == n and row["frames"] > 0
        assert 0 <= row["artefact_frames"] <= row["frames"] and 0 <= row["clips_with_artefacts"] <= n
        assert 0 <= row["direction_error_median_deg"] <= row["direction_error_p95_deg"] <= 180
    assert report["frames_per_s_batched"] > 0 and 0 < report["live_us_median"] <= report["live_us_p99"]
    assert report["method"] == "chain"


def test_bench_capture_rejects_an_empty_folder(tmp_path: Path) -> None:
    proc = run_core("bench", "capture", str(tmp_path))
    assert proc.returncode != 0 and str(tmp_path) in proc.stderr


def test_rig_that_needs_a_joint_map_and_a_z_up_file(tmp_path: Path) -> None:
    from tests.test_io_bvh_rigs import MMD_NAMES, RIGS, _mmd_file

    src = _mmd_file(tmp_path)
    out = tmp_path / "mmd.csv"
    proc = run_core("angles", str(src), "-o", str(out))
    assert proc.returncode != 0 and not out.exists()
    assert "joints found:" in proc.stderr and "左腕" in proc.stderr and "--joint-map" in proc.stderr
    jm = tmp_path / "mmd.toml"
    jm.write_text("".join(f'{role} = "{name}"\n' for name, role in MMD_NAMES.items()), encoding="utf-8")
    proc = run_core("angles", str(src), "--joint-map", str(jm), "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    proc = run_core("angles", str(src), "--joint-map", str(tmp_path / "none.toml"), "-o", str(out))
    assert proc.returncode != 0 and "none.toml" in proc.stderr
    # A Z-up Blender file: detected, or forced; refusing the turn leaves the torso lying down.
    lean = {}
    for flag in ("auto", "z", "y"):
        proc = run_core("angles", str(RIGS / "blender_rigify_zup.bvh"), "--up", flag, "--human", "-o", str(out))
        assert proc.returncode == 0, proc.stderr
        header, rows = read_rows(out)
        lean[flag] = float(rows[0][header.index("torso_lean")])
    assert abs(lean["auto"]) < 1 and abs(lean["z"]) < 1 and abs(lean["y"]) > 60


def test_method_flag_chooses_the_robot_chain_or_the_papers_angles(tmp_path: Path) -> None:
    chain, geometric = tmp_path / "chain.csv", tmp_path / "geometric.csv"
    r = run_core("angles", "demo://", "-o", str(chain))
    assert r.returncode == 0, r.stderr
    assert "(chain)" in r.stdout
    r = run_core("angles", "demo://", "-o", str(geometric), "--method", "geometric")
    assert r.returncode == 0, r.stderr
    assert "(geometric)" in r.stdout
    head, rows_c = read_rows(chain)
    _, rows_g = read_rows(geometric)
    k = head.index("r_shoulder_roll")
    assert any(a[k] != b[k] for a, b in zip(rows_c, rows_g))


def test_train_takes_the_same_rig_options_and_an_angle_csv(tmp_path: Path) -> None:
    from tests.test_io_bvh_rigs import MMD_NAMES, _mmd_file

    src = _mmd_file(tmp_path)
    proc = run_core("train", str(src), "-o", str(tmp_path / "no.json"))
    assert proc.returncode != 0 and "--joint-map" in proc.stderr and not (tmp_path / "no.json").exists()
    jm = tmp_path / "mmd.toml"
    jm.write_text("".join(f'{role} = "{name}"\n' for name, role in MMD_NAMES.items()), encoding="utf-8")
    proc = run_core("train", str(src), "--joint-map", str(jm), "--up", "y", "-o", str(tmp_path / "mmd.json"))
    assert proc.returncode == 0, proc.stderr
    # The robot angles `angles` writes (perhaps edited) are learned as they are.
    angles_csv = tmp_path / "demo.csv"
    assert run_core("angles", "demo://?seconds=6", "-o", str(angles_csv)).returncode == 0
    out = tmp_path / "demo.json"
    proc = run_core("train", str(angles_csv), "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "  sections: intro 0.0-" in proc.stdout        # whether the motion has a loop to hold, and where
    # an output train cannot write is refused before the learning, naming it (-o x.csv wrote JSON into x.csv)
    bad = run_core("train", str(angles_csv), "-o", str(tmp_path / "motion.csv"))
    assert bad.returncode == 2 and "OUT.json" in bad.stderr and not (tmp_path / "motion.csv").exists()
    bad = run_core("train", str(angles_csv), "-o", str(tmp_path / "nowhere" / "m.json"))
    assert bad.returncode == 2 and "does not exist" in bad.stderr and "NRMSE" not in bad.stdout
    motion = LearnedMotion.from_json(out.read_text())
    header, rows = read_rows(angles_csv)
    assert set(motion.joint_names) <= set(header[1:]) and "r_shoulder_pitch" in motion.joint_names
    assert "NRMSE" in proc.stdout
    proc = run_core("train", str(angles_csv), "--up", "z", "-o", str(tmp_path / "x.json"))
    assert proc.returncode == 2 and "apply to skeleton recordings" in proc.stderr
    human = tmp_path / "human.csv"
    assert run_core("angles", "demo://?seconds=2", "--human", "-o", str(human)).returncode == 0
    proc = run_core("train", str(human), "-o", str(tmp_path / "x.json"))
    assert proc.returncode == 2 and "human.csv, line 1: unknown joint" in proc.stderr
    assert not (tmp_path / "x.json").exists()


def test_train_refuses_wild_angles_clearly_instead_of_a_traceback(tmp_path: Path) -> None:
    wild = tmp_path / "wild.csv"
    wild.write_text("time,r_elbow\n0,1\n0.1,1e9\n0.2,5\n0.3,7\n")
    proc = run_core("train", str(wild), "-o", str(tmp_path / "x.json"))
    assert proc.returncode == 2 and "wild.csv, line 3: column 'r_elbow': 1e+09 degrees is not a joint angle" \
        in proc.stderr and "Traceback" not in proc.stderr
    swing = tmp_path / "swing.csv"   # each angle in bounds, but no motion within the player's bounds fits it
    swing.write_text("time,r_elbow\n0,1\n0.1,3000\n0.2,-3000\n0.3,3000\n0.4,-3000\n")
    proc = run_core("train", str(swing), "-o", str(tmp_path / "x.json"))
    assert proc.returncode == 2 and "learner failed on this clip" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "x.json").exists()
