"""numba's cache of the arm-chain kernels: a change to any kernel module takes effect on the next run."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from core.capture.chain_kernel import HAVE_NUMBA, KERNEL_MODULES, drop_stale_cache, numba_cache_subpath

REPO = Path(__file__).resolve().parent.parent


def test_the_cache_is_dropped_when_any_kernel_source_changes(tmp_path):
    pkg, cache = tmp_path / "pkg", tmp_path / "cache"
    pkg.mkdir()
    cache.mkdir()
    for name in KERNEL_MODULES:
        (pkg / f"{name}.py").write_text(f"# {name}\n")

    def fake_entries():
        for name in ("chain_solve.solve_frame-57.py311", "chain_kernel._descend-204.py311"):
            (cache / f"{name}.nbi").write_bytes(b"index")
            (cache / f"{name}.1.nbc").write_bytes(b"code")

    fake_entries()
    other = cache / "kernels.rhythm_sum-113.py311.nbi"        # another module's cache stays
    other.write_bytes(b"index")
    assert drop_stale_cache(pkg, cache) is True                  # no stamp yet: dropped, stamped
    assert not list(cache.glob("chain_*.nb?")) and other.exists()
    fake_entries()
    assert drop_stale_cache(pkg, cache) is False                 # same sources: kept
    assert len(list(cache.glob("chain_*.nb?"))) == 4
    (pkg / "chain_kernel.py").write_text("# chain_kernel, changed\n")
    assert drop_stale_cache(pkg, cache) is True                  # one module changed: all of them dropped
    assert not list(cache.glob("chain_*.nb?"))


def test_checkouts_sharing_one_numba_cache_dir_keep_each_others_cache(tmp_path, monkeypatch):
    shared = tmp_path / "numba-cache"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(shared))
    checkouts = [tmp_path / "a" / "capture", tmp_path / "b" / "capture"]
    for i, pkg in enumerate(checkouts):
        pkg.mkdir(parents=True)
        for name in KERNEL_MODULES:
            (pkg / f"{name}.py").write_text(f"# {name}, checkout {i}\n")   # different sources
    folders = [shared / numba_cache_subpath(pkg) for pkg in checkouts]
    assert folders[0] != folders[1] and folders[0].name.startswith("capture_")
    for folder in folders:
        folder.mkdir(parents=True)
        (folder / "chain_solve.solve_frame-57.py311.nbi").write_bytes(b"index")
    assert drop_stale_cache(checkouts[0]) is True and drop_stale_cache(checkouts[1]) is True
    for folder in folders:                                        # each stamped its own folder
        (folder / "chain_solve.solve_frame-57.py311.nbi").write_bytes(b"index")
    # alternate runs of the two checkouts keep both caches (one stamp at the root dropped them every time)
    for _ in range(2):
        assert drop_stale_cache(checkouts[0]) is False and drop_stale_cache(checkouts[1]) is False
    assert all((f / "chain_solve.solve_frame-57.py311.nbi").exists() for f in folders)


PROBE = """
import numpy as np
from core.capture import chain_solve
axes = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
down = np.array([0.0, 0.0, -1.0])
lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
ups = np.array([[0.0, 0.6, -0.8]]); fores = np.array([[0.8, 0.0, -0.6]])
q, cost = np.empty((1, 3)), np.empty(1)
chain_solve.solve_independent(axes, down, down, 2, lo, hi, ups, fores, np.zeros((1, 3)), 0.0, 0.0, 1.0, q, cost)
print(repr(float(cost[0])))
"""


@pytest.mark.skipif(not HAVE_NUMBA, reason="needs numba (its cache is what is tested)")
def test_a_changed_kernel_is_compiled_again_not_loaded_stale(tmp_path):
    # chain_solve's cached solve_frame has chain_kernel's _cost compiled in: numba alone checks only
    # chain_solve.py, so changing chain_kernel.py used to leave the old cost in use.
    shutil.copytree(REPO / "core", tmp_path / "core", ignore=shutil.ignore_patterns("__pycache__"))

    def run() -> float:
        out = subprocess.run([sys.executable, "-c", PROBE], cwd=tmp_path, capture_output=True, text=True,
                             timeout=600, env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"})
        assert out.returncode == 0, out.stderr
        return float(out.stdout.strip().splitlines()[-1])

    before = run()
    assert before > 1e-3                                          # a pose the arm cannot match exactly
    assert run() == before                                        # loaded from the cache: same answer
    kernel = tmp_path / "core" / "capture" / "chain_kernel.py"
    text = kernel.read_text()
    marker = "            c += lam * (q[i] - prior[i]) ** 2\n    return c\n"
    assert marker in text
    kernel.write_text(text.replace(marker, marker.replace("    return c\n", "    return 3.0 * c\n")))
    assert run() == pytest.approx(3.0 * before, rel=1e-9, abs=1e-12)
