"""SIGKILL a process while it saves a library, 100 times: the file is always whole, old or new."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from core.io.library import Library
from core.io.msr import read_msr
from tests.test_library_support import rich_library

REPO = Path(__file__).resolve().parent.parent
TRIALS = 100

# A helper process loads libraries A and B once, then for every "go" forks a saver
# that writes the version the target does not hold, then the other, and so on,
# until it is SIGKILLed; so every kill races an old-to-new replace. The helper
# reports the saver's pid and then its wait status. Forking spares each trial
# the interpreter start, so 100 kills fit in well under a minute.
CHILD = """
import os, sys
from pathlib import Path
from core.io.library import Library
a, b = Library.load(sys.argv[1]), Library.load(sys.argv[2])
target = Path(sys.argv[3])
bytes_a = a.to_bytes()
for line in sys.stdin:
    if line.strip() != "go":
        break
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        order = (b, a) if target.read_bytes() == bytes_a else (a, b)
        os.write(w, b"x")
        os.close(w)
        while True:
            order[0].save(target)
            order[1].save(target)
    os.close(w)
    os.read(r, 1)
    os.close(r)
    print(pid, flush=True)
    print(os.waitpid(pid, 0)[1], flush=True)
"""


@pytest.mark.slow
def test_killed_save_leaves_old_or_new_library(msr_files, tmp_path):
    # A show-sized library: 10 real recordings, each with two trajectories and a model,
    # plus four smaller motions (about 0.35 MB).
    clips = [read_msr(f) for f in msr_files[::27][:10]]
    lib_a = rich_library(clips, seed=1)
    lib_b = rich_library(clips, seed=2)
    lib_b.set_notes(lib_b.names()[0], "version B")
    src_a, src_b = tmp_path / "a.upglib", tmp_path / "b.upglib"
    lib_a.save(src_a)
    lib_b.save(src_b)
    bytes_a, bytes_b = src_a.read_bytes(), src_b.read_bytes()
    assert bytes_a != bytes_b and len(bytes_a) > 200_000

    target = tmp_path / "show.upglib"
    t0 = time.perf_counter()
    lib_a.save(target)
    lib_b.save(target)
    cycle = time.perf_counter() - t0  # one A-then-B save cycle, to spread the kills over it
    lib_a.save(target)

    env = dict(os.environ, PYTHONPATH=str(REPO))
    rng = np.random.default_rng(12345)
    outcomes = {"old": 0, "new": 0}  # the version before the trial kept, or the other one written
    state = "A"
    spread, run_old = cycle, 0
    helper = subprocess.Popen([sys.executable, "-c", CHILD, str(src_a), str(src_b), str(target)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, cwd=REPO, env=env, text=True)
    saver = None  # pid of a saver not yet reaped, killed on the way out if the test fails
    try:
        for trial in range(TRIALS):
            helper.stdin.write("go\n")
            helper.stdin.flush()
            saver = int(helper.stdout.readline())
            time.sleep(float(rng.uniform(0, spread)))  # mostly during the first save, sometimes the second
            os.kill(saver, signal.SIGKILL)
            status = int(helper.stdout.readline())
            saver = None
            assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL, \
                f"trial {trial}: the saver ended by itself (status {status})"
            now = _check_target(target, bytes_a, bytes_b, lib_a.names(), trial)
            outcomes["old" if now == state else "new"] += 1
            # On a busy machine the child's saves take longer than this process's: when ten kills
            # in a row found the old version, spread the next ones over a longer time.
            run_old = run_old + 1 if now == state else 0
            if run_old >= 10:
                spread, run_old = spread * 2, 0
            state = now
    finally:
        if saver is not None:
            os.kill(saver, signal.SIGKILL)
        helper.stdin.close()
        helper.wait(timeout=30)
        helper.stdout.close()
    # Kills landed both before and after a replace, not always at the same point.
    assert outcomes["old"] > 0 and outcomes["new"] > 0, outcomes
    leftovers = list(tmp_path.glob(".show.upglib.*.tmp"))
    print(f"outcomes {outcomes}, cycle {cycle * 1000:.0f} ms, {len(leftovers)} temporaries left by killed saves")


def _check_target(target: Path, bytes_a: bytes, bytes_b: bytes, names: list[str], trial: int) -> str:
    """Which version the target holds ("A" or "B"), after checking it is whole and loads."""
    data = target.read_bytes()
    assert data in (bytes_a, bytes_b), f"trial {trial}: library is neither the old nor the new version"
    loaded = Library.load(target)  # and it loads, with its checksums
    assert loaded.names() == names
    backup = target.with_name(target.name + ".bak")
    assert backup.read_bytes() in (bytes_a, bytes_b), f"trial {trial}: backup damaged"
    return "A" if data == bytes_a else "B"
