"""``python -m app --bench --json OUT`` writes exactly the issue's keys (the bench itself is not
run here: it is a benchmark, and its figures depend on the machine)."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("pytestqt")

from PySide6.QtWidgets import QWidget  # noqa: E402

from app.bench import JSON_KEYS, GuiBench  # noqa: E402


def test_json_has_exactly_the_issues_keys(qtbot, tmp_path):
    parent = QWidget()
    qtbot.addWidget(parent)
    bench = GuiBench(parent, seconds=1.0)
    bench.results = {"idle_cpu_pct": 21.5, "stall_max_ms": 40.0, "stall_p99_ms": 12.0, "redraw_per_s": 33.1,
                     "fast_train_ms_median": 120.0, "something_else": 1.0}
    out = tmp_path / "bench.json"
    bench.write_json(str(out))
    data = json.loads(out.read_text())
    assert list(data) == ["idle_cpu_pct", "stall_max_ms", "stall_p99_ms", "redraw_per_s", "fast_train_ms_median"]
    assert list(data) == list(JSON_KEYS) and data["redraw_per_s"] == 33.1


def test_the_cli_takes_json(monkeypatch):
    from app.__main__ import build_parser

    args = build_parser().parse_args(["--bench", "--json", "out.json", "--seconds", "5"])
    assert args.bench and args.json == "out.json" and args.seconds == 5.0
