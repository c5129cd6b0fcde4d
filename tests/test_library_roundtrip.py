"""Library round trips, operations, migrations and safe saving on real files."""

from __future__ import annotations

import io
import json
import os
import time
import zipfile

import numpy as np
import pytest

from core.errors import LibraryError
from core.io.atomic import remove_stale_temporaries
from core.io.library import (MIGRATIONS, SCHEMA_VERSION, Library, Motion, decode_bytes, export_angles_csv,
                             export_model_json, import_model_json, import_recording, migrate,
                             save_motion_to_library)
from core.io.library.format import FORMAT_ID, array_to_npy
from core.io.msr import read_msr
from core.skeleton import SkeletonClip
from core.io.trajectory_csv import read_trajectory_csv
from core.upg.model import LearnedMotion
from tests.test_library_support import (assert_libraries_equal, assert_motions_equal, rich_library,
                                        synthetic_model, synthetic_trajectory)


@pytest.fixture(scope="module")
def clips(msr_files):
    return [read_msr(msr_files[i]) for i in (0, 40, 200)]


def test_everything_saved_loads_back_equal(clips, tmp_path):
    lib = rich_library(clips)
    path = tmp_path / "show.upglib"
    lib.save(path)
    assert not lib.dirty and lib.path == path
    loaded = Library.load(path)
    assert_libraries_equal(lib, loaded)
    # Lost MSR frames are stored as NaN positions and come back as NaN, invalid.
    assert loaded["recording only"].recording.joint_set.name == "kinect_v1"
    assert loaded["bvh clip"].recording.orientations is not None
    # Saving what was loaded gives the very same bytes (deterministic writer).
    again = tmp_path / "again.upglib"
    loaded.save(again)
    assert again.read_bytes() == path.read_bytes()


def test_metadata_is_readable_json(clips, tmp_path):
    lib = rich_library(clips[:1])
    lib.save(tmp_path / "a.upglib")
    with zipfile.ZipFile(tmp_path / "a.upglib") as zf:
        doc = json.loads(zf.read("library.json"))
        names = zf.namelist()
    assert doc["format"] == FORMAT_ID and doc["schema_version"] == SCHEMA_VERSION
    first = doc["motions"][0]
    assert first["robot_profile"] == "bioloid" and first["optimiser"] == "cma-es" and first["seed"] == 0
    assert first["optimiser_settings"] == {"sigma0": 0.3, "popsize": 12}
    assert first["metrics"]["jerk"] is None and first["recording"]["joint_set"] == {"name": "kinect_v1"}
    assert first["recording"]["frames"] == clips[0].n_frames
    assert all(n == "library.json" or n in doc["arrays"] for n in names)
    assert all(len(e["sha256"]) == 64 for e in doc["arrays"].values())


def test_operations_and_dirty_flag(clips, tmp_path):
    lib = Library()
    assert not lib.dirty
    lib.add(Motion(name="wave", recording=clips[0]))
    assert lib.dirty
    lib.save(tmp_path / "l.upglib")
    assert not lib.dirty
    lib.tag("wave", "arm", "arm", "greeting")
    assert lib["wave"].tags == ["arm", "greeting"] and lib.dirty
    lib.untag("wave", "arm")
    assert lib["wave"].tags == ["greeting"]
    lib.set_notes("wave", "slow")
    assert lib.duplicate("wave") == "wave (2)"
    assert lib.duplicate("wave") == "wave (3)"
    copy = lib["wave (2)"]
    assert copy.recording is not lib["wave"].recording
    np.testing.assert_array_equal(copy.recording.valid, clips[0].valid)
    lib.rename("wave (3)", "big wave")
    with pytest.raises(LibraryError, match="already has"):
        lib.rename("big wave", "wave")
    with pytest.raises(LibraryError, match="blanks"):
        lib.rename("big wave", " wave")
    with pytest.raises(LibraryError, match="no motion 'nope'"):
        lib.remove("nope")
    lib.remove("wave (2)")
    assert lib.names() == ["wave", "big wave"]
    with pytest.raises(LibraryError, match="already has"):
        lib.add(Motion(name="wave"))
    assert lib.add(Motion(name="wave"), on_clash="rename") == "wave (2)"
    replacement = Motion(name="wave", notes="new")
    lib.add(replacement, on_clash="replace")
    assert lib["wave"] is replacement and lib.names()[0] == "wave"
    lib.save()
    assert_libraries_equal(lib, Library.load(tmp_path / "l.upglib"))


def test_merge_resolves_clashes_predictably(clips):
    a = Library([Motion(name="wave", notes="a"), Motion(name="bow")])
    b = Library([Motion(name="wave", notes="b"), Motion(name="kick")])
    merged = Library([m.copy() for m in a])
    assert merged.merge(b) == ["wave (2)", "kick"]
    assert merged.names() == ["wave", "bow", "wave (2)", "kick"] and merged["wave (2)"].notes == "b"
    assert b["wave"].name == "wave"  # the other library is not changed
    skip = Library([m.copy() for m in a])
    skip.merge(b, on_clash="skip")
    assert skip["wave"].notes == "a" and skip.names() == ["wave", "bow", "kick"]
    replace = Library([m.copy() for m in a])
    replace.merge(b, on_clash="replace")
    assert replace["wave"].notes == "b"
    strict = Library([m.copy() for m in a])
    with pytest.raises(LibraryError, match="wave"):
        strict.merge(b, on_clash="error")
    assert strict.names() == ["wave", "bow"]


def test_merge_brings_the_shows_along_following_their_motions(clips):
    # Before, merging dropped the other library's shows without a word.
    from core.sound.shows import SayEvent, Show, ShowItem

    a = Library([Motion(name="wave", notes="a")])
    a.shows["opening"] = Show("opening", [ShowItem("wave")])
    b = Library([Motion(name="wave", notes="b"), Motion(name="kick")])
    b.shows["opening"] = Show("opening", [ShowItem("wave", say=[SayEvent(0.5, "hello", "en")]), ShowItem("kick")])
    b.shows["finale"] = Show("finale", [ShowItem("kick", seconds=3.0)])
    merged = Library([m.copy() for m in a])
    merged.shows = {k: v for k, v in a.shows.items()}
    merged.merge(b)
    assert set(merged.shows) == {"opening", "opening (2)", "finale"}
    assert [i.motion for i in merged.shows["opening"].items] == ["wave"]                 # ours, untouched
    assert [i.motion for i in merged.shows["opening (2)"].items] == ["wave (2)", "kick"]  # theirs, renamed
    assert merged.shows["opening (2)"].items[0].say == [SayEvent(0.5, "hello", "en")]
    assert [i.motion for i in b.shows["opening"].items] == ["wave", "kick"]              # theirs unchanged
    skip = Library([m.copy() for m in a])
    skip.shows = {"opening": a.shows["opening"]}
    skip.merge(b, on_clash="skip")
    assert set(skip.shows) == {"opening", "finale"} and skip.shows["opening"] is a.shows["opening"]
    strict = Library([Motion(name="other")])
    strict.shows = {"finale": Show("finale", [ShowItem("other")])}
    with pytest.raises(LibraryError, match="show 'finale'"):
        strict.merge(b, on_clash="error")
    assert strict.names() == ["other"]
    merged.to_bytes()                  # every item names a motion of the merged library


def test_save_keeps_backup_and_refuses_unstorable(clips, tmp_path):
    path = tmp_path / "l.upglib"
    lib = Library([Motion(name="one", recording=clips[0])])
    lib.save(path)
    first = path.read_bytes()
    lib.add(Motion(name="two"))
    lib.save()
    assert (tmp_path / "l.upglib.bak").read_bytes() == first
    assert Library.load(tmp_path / "l.upglib.bak").names() == ["one"]
    second = path.read_bytes()
    lib.get("two").optimiser_settings = {"sigma": float("nan")}
    with pytest.raises(LibraryError, match="motion 'two', field 'optimiser_settings'"):
        lib.save()
    lib.get("two").optimiser_settings = {"sigma": object()}
    with pytest.raises(LibraryError, match="object values cannot be stored"):
        lib.save()
    # A trajectory whose times go backwards would not load back: refused before writing.
    bad = synthetic_trajectory(np.random.default_rng(1), 5)
    bad.times[3] = 0.0
    lib.get("two").optimiser_settings = {}
    lib.get("two").trajectories["human"] = bad
    with pytest.raises(LibraryError, match="before writing.*motion 'two', trajectory 'human'.*increasing"):
        lib.save()
    assert path.read_bytes() == second
    # no temporaries left; the lock sidecar stays (core.io.library.lock)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["l.upglib", "l.upglib.bak", "l.upglib.lock"]


def test_values_marked_valid_but_not_finite_are_stored_as_invalid(clips, tmp_path):
    # A glitching source may mark NaN values valid; the motion must still save (as invalid there).
    clip = clips[0]
    positions = clip.positions.copy()
    positions[3, 5] = np.nan
    glitchy = SkeletonClip(clip.joint_set, clip.times, positions, clip.valid, source=clip.source)
    assert glitchy.valid[3, 5]
    traj = synthetic_trajectory(np.random.default_rng(2), clip.n_frames)
    traj.valid[:] = True
    lib = Library([Motion(name="glitchy", recording=glitchy, trajectories={"human": traj})])
    lib.save(tmp_path / "g.upglib")
    back = Library.load(tmp_path / "g.upglib")["glitchy"]
    np.testing.assert_array_equal(back.trajectories["human"].valid, np.isfinite(traj.angles))
    assert back.trajectories["human"].angles.tobytes() == traj.angles.tobytes()
    expected = clip.valid.copy()
    expected[3, 5] = False
    np.testing.assert_array_equal(back.recording.valid, expected)
    assert back.recording.positions.tobytes() == positions.tobytes()


def test_stale_temporaries_are_cleaned(tmp_path):
    target = tmp_path / "l.upglib"
    old = tmp_path / ".l.upglib.abc123.tmp"
    fresh = tmp_path / ".l.upglib.def456.tmp"
    other = tmp_path / ".other.upglib.abc.tmp"
    for p in (old, fresh, other):
        p.write_bytes(b"partial")
    os.utime(old, (time.time() - 3600, time.time() - 3600))
    assert remove_stale_temporaries(target) == [old]
    assert fresh.exists() and other.exists()


def test_import_export_and_train_target(msr_files, tmp_path):
    lib = Library()
    motion = import_recording(lib, msr_files[0])
    assert motion.name == msr_files[0].name.replace("_skeleton3D.txt", "")
    assert motion.recording.n_frames == read_msr(msr_files[0]).n_frames
    assert motion.trajectories["human"].n_frames == motion.recording.n_frames
    assert import_recording(lib, msr_files[0], angles=False).name == motion.name + " (2)"
    csv = tmp_path / "angles.csv"
    assert export_angles_csv(motion, csv, which="human") == "human"
    back = read_trajectory_csv(csv)
    assert back.joints == motion.trajectories["human"].joints
    np.testing.assert_allclose(back.angles, motion.trajectories["human"].angles, atol=1e-6, equal_nan=True)
    # by default an untrained take exports the robot angles train learns from (they read back as a robot CSV)
    from core.capture.pipeline import clip_to_robot
    from core.io.library.transfer import read_robot_angles_csv
    from core.robot import load_profile

    robot_csv = tmp_path / "robot.csv"
    assert "robot" not in motion.trajectories and export_angles_csv(motion, robot_csv) == "robot"
    expected = clip_to_robot(motion.recording, load_profile("bioloid"))
    back = read_robot_angles_csv(robot_csv, load_profile("bioloid"))
    np.testing.assert_allclose(back.angles, expected.angles, atol=1e-6, equal_nan=True)
    with pytest.raises(LibraryError, match="no learned model"):
        export_model_json(motion, tmp_path / "m.json")

    rng = np.random.default_rng(3)
    model = synthetic_model(rng)
    spec = f"{tmp_path / 'show.upglib'}::wave"
    assert save_motion_to_library(spec, model, clip=motion.recording) == "wave"
    show = Library.load(tmp_path / "show.upglib")
    assert show["wave"].model.to_dict() == model.to_dict() and show["wave"].optimiser == "cma-es"
    show.tag("wave", "keep")
    show.save()
    retrained = synthetic_model(rng, seed=99)
    save_motion_to_library(spec, retrained)
    show = Library.load(tmp_path / "show.upglib")
    assert show.names() == ["wave"] and show["wave"].seed == 99 and show["wave"].tags == ["keep"]
    assert show["wave"].recording is not None  # kept from the earlier entry
    out = tmp_path / "wave.json"
    export_model_json(show["wave"], out)
    assert LearnedMotion.from_json(out.read_text()).to_dict() == retrained.to_dict()
    assert import_model_json(show, out).name == "wave (2)"
    with pytest.raises(LibraryError, match="LIB::NAME"):
        save_motion_to_library(str(tmp_path / "x.upglib"), model)


def _v0_file(clip) -> bytes:
    """A hand-made version-0 library (the draft format), one recording."""
    members = {
        "arrays/a/recording.times.npy": array_to_npy(clip.times),
        "arrays/a/recording.positions.npy": array_to_npy(clip.positions),
        "arrays/a/recording.valid.npy": array_to_npy(clip.valid),
    }
    doc = {"format": FORMAT_ID, "schema_version": 0, "motions": {"old wave": {
        "id": "a", "tags": "arm, greeting", "date": "2025-03-01T10:00:00+00:00", "optimizer": None,
        "recording": {"joint_set": {"name": "kinect_v1"}, "source": "old", "meta": {},
                      "times": "arrays/a/recording.times.npy", "positions": "arrays/a/recording.positions.npy",
                      "valid": "arrays/a/recording.valid.npy"},
        "trajectories": {}, "model": None}}}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("library.json", json.dumps(doc))
        for name, blob in members.items():
            zf.writestr(name, blob)
    return buf.getvalue()


def test_version_0_file_is_migrated(clips, tmp_path):
    path = tmp_path / "old.upglib"
    path.write_bytes(_v0_file(clips[1]))
    lib = Library.load(path)
    m = lib["old wave"]
    assert m.tags == ["arm", "greeting"] and m.created == m.modified == "2025-03-01T10:00:00+00:00"
    assert m.recording.positions.tobytes() == clips[1].positions.tobytes()
    lib.save()  # rewritten in the current version, the old one kept as backup
    assert json.loads(zipfile.ZipFile(path).read("library.json"))["schema_version"] == SCHEMA_VERSION
    assert json.loads(zipfile.ZipFile(tmp_path / "old.upglib.bak").read("library.json"))["schema_version"] == 0
    assert_motions_equal(m, Library.load(path)["old wave"])


def test_migration_chain_and_newer_versions():
    def v1_to_v2(doc, members):
        doc = dict(doc, schema_version=2)
        doc["motions"] = [dict(m, rating=5) for m in doc["motions"]]
        return doc, members

    registry = dict(MIGRATIONS)
    registry[1] = v1_to_v2
    doc = {"format": FORMAT_ID, "schema_version": 1, "motions": [{"name": "x"}], "arrays": {}}
    new, _ = migrate(doc, {}, "f", target=2, registry=registry)
    assert new["schema_version"] == 2 and new["motions"][0]["rating"] == 5
    with pytest.raises(LibraryError, match="no migration to 2"):
        migrate(doc, {}, "f", target=2)
    with pytest.raises(LibraryError, match="newer program"):
        migrate(dict(doc, schema_version=7), {}, "f")
    with pytest.raises(LibraryError, match="cannot upgrade from schema_version 0"):
        migrate({"format": FORMAT_ID, "schema_version": 0, "motions": []}, {}, "f")


def test_failed_load_leaves_caller_library_alone(clips, tmp_path):
    current = Library([Motion(name="keep me", recording=clips[0])])
    bad = tmp_path / "bad.upglib"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(100))
    with pytest.raises(LibraryError, match="not a motion library"):
        current = Library.load(bad)
    assert current.names() == ["keep me"]
    with pytest.raises(LibraryError, match="no such file"):
        decode_bytes(tmp_path / "missing.upglib")


def _bvh_text(frames: int = 4) -> str:
    """A small CMU-style BVH file: hips, spine, neck, head and both arms."""
    def joint(name, offset, children, indent):
        pad = "  " * indent
        body = "".join(children) if children else f"{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 2 0\n{pad}  }}\n"
        return (f"{pad}JOINT {name}\n{pad}{{\n{pad}  OFFSET {offset}\n"
                f"{pad}  CHANNELS 3 Zrotation Xrotation Yrotation\n{body}{pad}}}\n")
    arm = lambda side, x: joint(f"{side}Arm", f"{x} 0 0", [joint(f"{side}ForeArm", f"{x * 2} 0 0", [
        joint(f"{side}Hand", f"{x * 2} 0 0", [], 4)], 3)], 2)
    head = joint("Neck", "0 10 0", [joint("Head", "0 4 0", [], 3), arm("Left", 3), arm("Right", -3)], 1)
    text = ("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n"
            "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
            + joint("Spine", "0 8 0", [head], 1) + "}\n")
    n_channels = text.count("CHANNELS 3") * 3 + 6
    rows = [" ".join(f"{(i * 7 + c) % 30 - 15:.2f}" for c in range(n_channels)) for i in range(frames)]
    return text + f"MOTION\nFrames: {frames}\nFrame Time: 0.033333\n" + "\n".join(rows) + "\n"


def test_bvh_recording_round_trip(tmp_path):
    bvh = tmp_path / "take.bvh"
    bvh.write_text(_bvh_text())
    lib = Library()
    motion = import_recording(lib, bvh)
    clip = motion.recording
    assert motion.name == "take" and clip.joint_set.name != "kinect_v1" and clip.orientations is not None
    lib.save(tmp_path / "bvh.upglib")
    with zipfile.ZipFile(tmp_path / "bvh.upglib") as zf:
        stored = json.loads(zf.read("library.json"))["motions"][0]["recording"]["joint_set"]
    assert stored["joints"] == list(clip.joint_set.joints) and stored["parents"] == list(clip.joint_set.parents)
    assert_motions_equal(motion, Library.load(tmp_path / "bvh.upglib")["take"])


def test_save_keeps_file_mode(tmp_path):
    path = tmp_path / "l.upglib"
    lib = Library([Motion(name="one")])
    lib.save(path)
    os.chmod(path, 0o640)
    lib.add(Motion(name="two"))
    lib.save()
    assert path.stat().st_mode & 0o777 == 0o640
