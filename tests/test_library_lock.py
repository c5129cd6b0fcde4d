"""No lost updates (issue 15, item 10): every library read-modify-write holds the file's lock.

Before: ``train ... -o LIB::NAME`` loaded, edited and saved with no lock while
the GUI might save the same file, and every save with a backup used the one
fixed temporary name ``.LIB.bak.tmp``. Real processes race here: the
``LIB::NAME`` saves of two programs must all survive, two unlocked writers
must never collide on a temporary name, a busy lock makes the command line
wait (saying so) and the GUI give up quickly with a clear message, and a
GUI-style save merges what another program saved meanwhile.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from core.errors import LibraryError
from core.io.atomic import atomic_write_bytes
from core.io.library import Library, Motion, save_motion_to_library
from core.io.library.lock import LibraryLockedError, library_lock, lock_path
from core.io.library.merge import merge_versions
from tests.test_library_support import synthetic_model

REPO = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONPATH=str(REPO))

# Each racer waits for the start file, then stores N trained-looking models as LIB::<tag><i>,
# each one a whole load-add-save, as `train -o LIB::NAME` does.
RACER = """
import sys, time
from pathlib import Path
import numpy as np
from core.io.library import save_motion_to_library
from tests.test_library_support import synthetic_model
lib, tag, n, start = sys.argv[1], sys.argv[2], int(sys.argv[3]), Path(sys.argv[4])
model = synthetic_model(np.random.default_rng(len(tag)))
while not start.exists():
    time.sleep(0.001)
for i in range(n):
    save_motion_to_library(f"{lib}::{tag}{i}", model)
print("done", flush=True)
"""

# Two writers of one file with backups and no lock at all (what any other program might do).
WRITER = """
import sys, time
from pathlib import Path
from core.io.atomic import atomic_write_bytes
target, tag, n, start = Path(sys.argv[1]), sys.argv[2].encode(), int(sys.argv[3]), Path(sys.argv[4])
while not start.exists():
    time.sleep(0.001)
for i in range(n):
    atomic_write_bytes(target, tag * 1000 + str(i).encode(), keep_backup=True)
print("done", flush=True)
"""


def _race(script: str, args_a: list, args_b: list, start: Path) -> list[subprocess.CompletedProcess]:
    procs = [subprocess.Popen([sys.executable, "-c", script, *map(str, args)], cwd=REPO, env=ENV,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for args in (args_a, args_b)]
    time.sleep(1.0)  # both interpreters up and waiting
    start.touch()
    out = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=300)
        out.append(subprocess.CompletedProcess(p.args, p.returncode, stdout, stderr))
    return out


def test_two_processes_racing_library_saves_lose_nothing(tmp_path):
    lib = tmp_path / "show.upglib"
    Library([Motion("existing", notes="before the race")]).save(lib)
    n = 12
    start = tmp_path / "go"
    results = _race(RACER, [lib, "a", n, start], [lib, "b", n, start], start)
    for r in results:
        assert r.returncode == 0 and "done" in r.stdout, r.stderr
    names = set(Library.load(lib).names())
    expected = {"existing"} | {f"a{i}" for i in range(n)} | {f"b{i}" for i in range(n)}
    assert names == expected, f"lost: {sorted(expected - names)}"
    assert Library.load(lib).get("existing").notes == "before the race"
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    assert leftovers == []


def test_unlocked_writers_never_share_a_temporary_name(tmp_path):
    target = tmp_path / "file.bin"
    atomic_write_bytes(target, b"start")
    start = tmp_path / "go"
    results = _race(WRITER, [target, "A", 300, start], [target, "B", 300, start], start)
    for r in results:
        assert r.returncode == 0 and "done" in r.stdout, r.stderr
    final, backup = target.read_bytes(), target.with_name("file.bin.bak").read_bytes()
    assert final[:1000] in (b"A" * 1000, b"B" * 1000) and backup[:5] in (b"start", b"A" * 5, b"B" * 5)
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


# Holds the lock until told to let go (a line on stdin, or stdin closed), at most 120 s:
# a fixed hold time raced the other side's start-up on a busy machine.
HOLDER = """
import select, sys
from core.io.library.lock import library_lock
with library_lock(sys.argv[1]):
    print("held", flush=True)
    select.select([sys.stdin], [], [], 120.0)
"""


def _hold(lib: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(lib)], cwd=REPO, env=ENV,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def _release(holder: subprocess.Popen) -> None:
    holder.stdin.close()
    holder.wait(timeout=60)


def test_a_held_lock_makes_writers_wait_or_give_up_naming_the_holder(tmp_path):
    lib = tmp_path / "show.upglib"
    Library([Motion("wave")]).save(lib)
    holder = _hold(lib)
    try:
        with pytest.raises(LibraryLockedError, match=f"another program is saving this library \\(pid {holder.pid}"):
            Library.load(lib).save(lock_timeout_s=0.3)
        assert Library.load(lib).names() == ["wave"]
        # The command line waits, says so, and goes on once the other program is done.
        proc = subprocess.Popen([sys.executable, "-m", "core.cli.library", str(lib), "tag", "wave", "show"],
                                cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        first = proc.stderr.readline()
        assert f"waiting: {lib} is locked by pid {holder.pid}" in first
        assert proc.poll() is None              # still waiting while the lock is held
        _release(holder)
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, first + err
    finally:
        _release(holder)
    assert Library.load(lib).get("wave").tags == ["show"]
    assert lock_path(lib).exists()


def test_the_lock_is_reentrant_in_a_thread_and_exclusive_between_threads(tmp_path):
    lib = tmp_path / "show.upglib"
    order = []
    with library_lock(lib):
        with library_lock(lib):   # the CLI holds it around Library.save, which takes it again
            Library([Motion("x")]).save(lib)
        def other_thread():
            with library_lock(lib):
                order.append("other thread")

        worker = threading.Thread(target=other_thread)
        worker.start()
        worker.join(0.3)
        assert worker.is_alive() and order == []
        order.append("released")
    worker.join(10)
    assert order == ["released", "other thread"]


def test_gui_style_save_merges_what_another_program_saved(tmp_path):
    lib = tmp_path / "show.upglib"
    model = synthetic_model(np.random.default_rng(0))
    Library([Motion("wave", notes="v1"), Motion("old")]).save(lib)
    gui = Library.load(lib)                      # the GUI opens the file ...
    save_motion_to_library(f"{lib}::trained", model)    # ... train -o LIB::trained runs meanwhile ...
    other = Library.load(lib)
    other.remove("old")
    other.save()                                 # ... and another program removes a motion
    gui.add(Motion("recorded"))                  # ... while the puppeteer records a take
    gui.set_notes("wave", "v2")
    gui.save(on_disk_change="merge")
    back = Library.load(lib)
    assert back.names() == ["wave", "recorded", "trained"]
    assert back.get("wave").notes == "v2" and back.get("trained").model is not None
    assert gui.names() == back.names()
    assert any("'trained' was added by another program" in n for n in gui.merge_notes)
    # A plain save keeps the old meaning: this object's content replaces the file.
    plain = Library.load(lib)
    save_motion_to_library(f"{lib}::again", model)
    plain.save()
    assert "again" not in Library.load(lib).names()


def test_merge_keeps_both_versions_of_a_motion_changed_on_both_sides():
    base = [Motion("a", notes="base"), Motion("b"), Motion("c")]
    ours = [Motion("a", notes="ours"), Motion("b", notes="changed here"), Motion("c")]
    theirs = [Motion("a", notes="theirs"), Motion("c", notes="changed there")]  # and b removed there
    merged, notes = merge_versions(base, ours, theirs)
    assert [(m.name, m.notes) for m in merged] == [("a", "ours"), ("a (on disk)", "theirs"),
                                                   ("b", "changed here"), ("c", "changed there")]
    assert len(notes) == 2
    merged, _ = merge_versions(base, [Motion("b"), Motion("c")], [Motion("a", notes="theirs"), Motion("b"),
                                                                 Motion("c")])
    assert [(m.name, m.notes) for m in merged] == [("b", ""), ("c", ""), ("a", "theirs")]  # removed here, changed there
    merged, _ = merge_versions(base, [Motion("b"), Motion("c")], base)
    assert [m.name for m in merged] == ["b", "c"]                 # removed here, unchanged there


def test_save_as_over_another_file_replaces_it(tmp_path):
    a, b = tmp_path / "a.upglib", tmp_path / "b.upglib"
    Library([Motion("in b")]).save(b)
    lib = Library([Motion("x")])
    lib.save(a)
    lib.save(b, on_disk_change="merge")   # the user chose b in a Save As dialog
    assert Library.load(b).names() == ["x"]
    with pytest.raises(LibraryError, match="on_disk_change must be one of"):
        lib.save(on_disk_change="ask")


def test_gui_save_merges_and_reports_a_busy_file(qtbot, tmp_path):
    from app.model import AppModel

    lib = tmp_path / "show.upglib"
    Library([Motion("wave")]).save(lib)
    model = AppModel("bioloid", preview=False)
    messages = []
    model.statusMessage.connect(messages.append)
    assert model.open_library(lib)
    save_motion_to_library(f"{lib}::trained", synthetic_model(np.random.default_rng(1)))
    model.add_motion(Motion("take 1"))
    assert model.save_library()
    assert Library.load(lib).names() == ["wave", "take 1", "trained"]
    assert "trained" in model.library.names()
    assert "merged from disk" in messages[-1] and "'trained'" in messages[-1]
    holder = _hold(lib)
    try:
        model.add_motion(Motion("take 2"))
        assert not model.save_library()        # gives up after GUI_LOCK_TIMEOUT_S, nothing written
        assert model.dirty and "take 2" not in Library.load(lib).names()
        assert f"another program is saving this library (pid {holder.pid}" in model.errors.entries[-1].message
    finally:
        _release(holder)
    assert model.save_library() and "take 2" in Library.load(lib).names()
