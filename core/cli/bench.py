"""``python -m core bench TOPIC``: benchmarks (never timed assertions in tests).

Each topic lives in its own module as ``add_<topic>_bench_args(parser)`` and
``run_<topic>_bench(args) -> int``; this file only wires them up, importing a
topic's module when that topic runs.
"""

from __future__ import annotations

import argparse
import importlib

# topic -> (module, help)
TOPICS: dict[str, tuple[str, str]] = {
    "formats": ("core.io.formats", "file readers/writers and the demo performer"),
    "capture": ("core.capture.bench", "skeleton -> angles throughput (batch) and live per-frame latency"),
    "playback": ("core.upg.bench", "on-line UPG tick cost and batch rollout throughput"),
    "learn": ("core.optim.bench", "learners on the MSR clips: the paper's Table 1"),
    "library": ("core.io.library.bench", "library save/load cost and file size"),
    "bus": ("core.io.dynamixel.bench", "servo bus latency, loop jitter, emergency-stop latency, preview fps"),
    "mirror": ("core.sources.bench", "live imitation latency and sustained input rate"),
}


def register(subparsers: argparse._SubParsersAction) -> None:
    bench = subparsers.add_parser("bench", help="run a benchmark", description=__doc__.splitlines()[0])
    topics = bench.add_subparsers(dest="topic", metavar="TOPIC")
    topics.required = True
    for topic, (module_name, help_text) in TOPICS.items():
        p = topics.add_parser(topic, help=help_text, description=help_text)
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name and module_name.startswith(exc.name):
                p.set_defaults(func=_unavailable(topic, module_name, "module missing"))
                continue
            p.set_defaults(func=_unavailable(topic, module_name, f"import failed: {exc}"))
            continue
        except Exception as exc:  # a broken topic must not take the other commands down
            p.set_defaults(func=_unavailable(topic, module_name, f"import failed: {exc!r}"))
            continue
        getattr(module, f"add_{topic}_bench_args")(p)
        p.set_defaults(func=getattr(module, f"run_{topic}_bench"))


def _unavailable(topic: str, module_name: str, why: str):
    def run(args: argparse.Namespace) -> int:
        print(f"error: benchmark {topic!r} is not available ({module_name}: {why})")
        return 2

    return run
