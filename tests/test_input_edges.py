"""Input edge cases an audit found handled silently: library CLI actions, UDP datagrams, skeleton CSV headers.

Each test fails on the code before the fix: the action changed the file or exited 0, the
datagram was accepted, the CSV loaded.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from core.cli.library import main as library_main
from core.errors import InputFormatError, LibraryError
from core.io.library import Library, Motion
from core.io.skeleton_csv import read_skeleton_csv, write_skeleton_csv
from core.joint_sets import KINECT_V1, bvh_joint_set
from core.skeleton import SkeletonClip
from core.sources.udp_json import JsonUdpSource, MalformedFrame, parse_json_frame
from core.upg.model import LearnedMotion
from tests.test_library_support import synthetic_model


# --- library CLI -------------------------------------------------------------------------------

def _library(path: Path, tags: tuple[str, ...] = ("arm",)) -> Path:
    """A library with one tagged model motion 'wave', saved twice so that LIB.bak exists."""
    lib = Library()
    lib.add(Motion.from_model("wave", synthetic_model(np.random.default_rng(0))))
    lib.tag("wave", *tags)
    lib.save(path)
    lib.set_notes("wave", "second save")
    lib.save()
    assert path.with_name(path.name + ".bak").exists()
    return path


def _bytes(path: Path) -> tuple[bytes, bytes]:
    return path.read_bytes(), path.with_name(path.name + ".bak").read_bytes()


def test_untag_of_an_absent_tag_fails_and_leaves_lib_and_bak_alone(tmp_path, capsys):
    lib = _library(tmp_path / "a.upglib", tags=("arm", "slow"))
    before = _bytes(lib)
    assert library_main([str(lib), "untag", "wave", "nosuchtag"]) == 2
    assert "no tag 'nosuchtag'" in capsys.readouterr().err
    # One tag present, one absent: nothing is removed either (a typo must not half-apply).
    assert library_main([str(lib), "untag", "wave", "slow", "nosuchtag"]) == 2
    assert _bytes(lib) == before
    assert Library.load(lib).get("wave").tags == ["arm", "slow"]
    assert library_main([str(lib), "untag", "wave", "slow"]) == 0  # a present tag still goes
    assert Library.load(lib).get("wave").tags == ["arm"]


def test_tag_with_tags_it_already_has_writes_nothing(tmp_path, capsys):
    lib = _library(tmp_path / "a.upglib", tags=("arm", "slow"))
    before = _bytes(lib)
    assert library_main([str(lib), "tag", "wave", "slow", "arm"]) == 0
    assert "already has" in capsys.readouterr().out
    assert _bytes(lib) == before
    assert library_main([str(lib), "tag", "wave", "slow", "new"]) == 0     # one new tag: saved
    assert Library.load(lib).get("wave").tags == ["arm", "slow", "new"]


def test_merge_of_a_library_into_itself_is_refused(tmp_path, capsys):
    lib = _library(tmp_path / "a.upglib")
    link = tmp_path / "link.upglib"
    link.symlink_to(lib)
    before = _bytes(lib)
    for other in (lib, tmp_path / "." / "a.upglib", link):
        assert library_main([str(lib), "merge", str(other)]) == 2
        assert "cannot merge a library into itself" in capsys.readouterr().err
    assert _bytes(lib) == before
    assert Library.load(lib).names() == ["wave"]


@pytest.mark.parametrize("kind", ["missing", "file"])
def test_recover_from_a_missing_folder_or_a_file_fails(tmp_path, capsys, kind):
    folder = tmp_path / "nosuch" if kind == "missing" else tmp_path / "plain.txt"
    if kind == "file":
        folder.write_text("not a folder")
    lib = tmp_path / "a.upglib"
    assert library_main([str(lib), "recover", str(folder)]) == 2
    err = capsys.readouterr().err
    assert str(folder) in err and ("no such folder" if kind == "missing" else "not a folder") in err
    assert not lib.exists()


def _no_joint_model_json(path: Path) -> Path:
    doc = synthetic_model(np.random.default_rng(1)).to_dict()
    doc["joints"] = []
    path.write_text(json.dumps(doc))
    return path


def test_add_of_a_model_without_joints_is_refused_naming_file_and_field(tmp_path, capsys):
    model = _no_joint_model_json(tmp_path / "nojoints.json")
    lib = tmp_path / "a.upglib"
    assert library_main([str(lib), "add", str(model)]) == 2
    err = capsys.readouterr().err
    assert str(model) in err and "field 'joints' is empty" in err
    assert not lib.exists()


def test_a_library_holding_a_model_without_joints_is_never_written(tmp_path):
    # Library.save decodes what it writes with the loader's checks: the same refusal, naming LIB and the field.
    # (a motion file of no joints no longer loads either: built directly, as a program could)
    model = LearnedMotion((), omega=2 * np.pi, duration=1.0)
    lib = Library()
    lib.add(Motion.from_model("empty", model))
    path = tmp_path / "a.upglib"
    with pytest.raises(LibraryError, match=r"motion 'empty', model: field 'joints' is empty"):
        lib.save(path)
    assert not path.exists()


# --- UDP datagrams -----------------------------------------------------------------------------

_GOOD = {"left_shoulder": [-0.2, 0.5, 2.5], "right_shoulder": [0.2, 0.5, 2.5]}
_BAD = {
    "seq true": {"seq": True, "joints": _GOOD},
    "seq 1e30 float": {"seq": 1e30, "joints": _GOOD},
    "seq 10**30 int": {"seq": 10 ** 30, "joints": _GOOD},
    "seq 2**63": {"seq": 2 ** 63, "joints": _GOOD},
    "seq negative": {"seq": -5, "joints": _GOOD},
    "t 1e308": {"t": 1e308, "joints": _GOOD},
    "t -1e11": {"t": -1e11, "joints": _GOOD},
    "t true": {"t": True, "joints": _GOOD},
    "t huge int": {"t": 10 ** 400, "joints": _GOOD},
    "coords 1e308": {"joints": {"left_shoulder": [1e308, 1e308, 1e308]}},
    "coord 1e7": {"joints": {"left_shoulder": [0.0, 1e7, 0.0]}},
    "coord huge int": {"joints": {"left_shoulder": [0, 10 ** 400, 0]}},
}


@pytest.mark.parametrize("case", sorted(_BAD))
def test_out_of_range_datagrams_are_dropped_and_counted(case):
    data = json.dumps(_BAD[case]).encode()
    with pytest.raises(MalformedFrame):
        parse_json_frame(data, 1.0)
    src = JsonUdpSource("udp://127.0.0.1:0", "127.0.0.1", 0)  # not started: no socket is bound
    src._datagram(data, 1.0)
    st = src.stats()
    assert (st.received, st.dropped_malformed) == (0, 1)


@pytest.mark.parametrize("data", [b"{" * 5000 + b"}" * 5000, b'{"seq": 1' + b"0" * 5000 + b"}"],
                         ids=["deep nesting", "5000-digit integer"])
def test_unparseable_json_is_a_malformed_frame_not_another_exception(data):
    with pytest.raises(MalformedFrame):
        parse_json_frame(data, 1.0)


def test_in_range_extremes_are_accepted():
    # Limits, not a tightening of what real senders send: a 63-bit counter, Unix-epoch seconds, millimetres.
    for doc in ({"seq": 0}, {"seq": 2 ** 63 - 1}, {"t": 1.7e9}, {"t": -1e10}):
        parse_json_frame(json.dumps({**doc, "joints": _GOOD}).encode(), 1.0)
    frame, _, _ = parse_json_frame(json.dumps({"joints": {"head": [2500, -1e6, 1e6]}}).encode(), 1.0)
    assert frame.valid[KINECT_V1.index("head")]


# --- skeleton CSV header -----------------------------------------------------------------------

_ROWS = "time,head_x,head_y,head_z\n0,0,1,2\n0.1,0,1,2\n"


@pytest.mark.parametrize("magic", ["# upg-puppetry skeleton csv v9", "# upg-puppetry skeleton csv",
                                   "# upg-puppetry skeleton csv v1.1"])
def test_unknown_skeleton_csv_version_is_refused_at_its_line(tmp_path, magic):
    path = tmp_path / "s.csv"
    path.write_text(f"{magic}\n# joint_set=kinect_v1\n{_ROWS}")
    with pytest.raises(InputFormatError, match="upg-puppetry skeleton csv v1") as info:
        read_skeleton_csv(path)
    assert info.value.line == 1 and info.value.path == str(path) and "unknown skeleton CSV version" in str(info.value)


@pytest.mark.parametrize("declared", ["nosuch", "kinect_v3", ""])
def test_unknown_joint_set_is_refused_at_its_line(tmp_path, declared):
    path = tmp_path / "s.csv"
    path.write_text(f"# upg-puppetry skeleton csv v1\n# joint_set={declared}\n{_ROWS}")
    with pytest.raises(InputFormatError, match="kinect_v1, kinect_v2, openni") as info:
        read_skeleton_csv(path)
    assert info.value.line == 2 and info.value.path == str(path) and f"unknown joint_set {declared!r}" in str(info.value)


def test_valid_headers_still_load(tmp_path):
    path = tmp_path / "k.csv"
    path.write_text(f"\ufeff# UPG-Puppetry skeleton CSV v1\r\n# joint_set=kinect_v1\r\n{_ROWS}")
    assert read_skeleton_csv(path).joint_set is KINECT_V1
    path.write_text(_ROWS)                                  # no comments at all
    assert read_skeleton_csv(path).joint_set.n_joints == 1
    # A custom set as write_skeleton_csv writes it (its name plus '# canonical=') reads back.
    names = ("neck", "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist")
    js = bvh_joint_set(names, (), name="my_rig")
    clip = SkeletonClip(joint_set=js, times=np.arange(3) / 30.0, positions=np.ones((3, len(names), 3)),
                        valid=np.ones((3, len(names)), dtype=bool))
    write_skeleton_csv(clip, tmp_path / "c.csv")
    back = read_skeleton_csv(tmp_path / "c.csv")
    assert back.joint_set.name == "my_rig" and back.joint_set.joints == names
