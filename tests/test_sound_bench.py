"""``bench sound`` runs on the product's path and writes exactly the issue's keys (short runs; no timing asserted)."""

from __future__ import annotations

import json
import subprocess
import sys

from core.sound.bench import KEYS
from core.sound.bench_sync import measure_sync

REPO = __import__("pathlib").Path(__file__).resolve().parent.parent


def test_following_removes_the_drift_the_free_running_motion_shows():
    # 20 s at +2000 ppm: 40 ms of drift free-running. Behaviour, not speed: the follower's drift is a
    # small fraction of it whatever the machine's load (its offsets include descheduling, bounded here loosely).
    free = measure_sync(20.0, drift_ppm=2000.0, follow=False)
    follow = measure_sync(20.0, drift_ppm=2000.0)
    assert free["drift_ms"] < -30.0
    assert abs(follow["drift_ms"]) < 10.0 and follow["samples"] > 1900


def test_the_command_writes_exactly_the_issues_keys(tmp_path):
    out = tmp_path / "sound.json"
    proc = subprocess.run([sys.executable, "-m", "core", "bench", "sound", "--only", "sync", "--seconds", "3",
                           "--json", str(out)], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    figures = json.loads(out.read_text())
    assert tuple(figures) == KEYS == ("sync_max_offset_ms", "sync_drift_ms", "envelope_latency_p99_ms",
                                      "stop_detection_pct", "stop_latency_ms_median", "false_alarms_per_10min")
    assert isinstance(figures["sync_max_offset_ms"], float) and figures["envelope_latency_p99_ms"] is None
    assert "baseline, motion on the engine's clock" in proc.stdout
    bad = subprocess.run([sys.executable, "-m", "core", "bench", "sound", "--only", "lyrics"], cwd=REPO,
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "unknown part 'lyrics'" in bad.stdout
