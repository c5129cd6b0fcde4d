"""``python -m core bench TOPIC``: benchmarks (never timed assertions in tests).

Each topic lives in its own module as ``add_<topic>_bench_args(parser)`` and
``run_<topic>_bench(args) -> int``; this file only wires them up, importing a
topic's module when that topic runs.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# topic -> (module, help)
TOPICS: dict[str, tuple[str, str]] = {
    "formats": ("core.io.formats", "file readers/writers and the demo performer"),
    "capture": ("core.capture.bench", "retargeting artefacts, jumps and direction error per folder; batch and live speed"),
    "playback": ("core.upg.bench", "on-line UPG tick cost and batch rollout throughput"),
    "learn": ("core.optim.bench", "learners on the MSR clips: the paper's Table 1"),
    "continue": ("core.optim.bench_continue", "learn the first half of each clip, play on, judge the rest"),
    "library": ("core.io.library.bench", "library save/load cost and file size"),
    "bus": ("core.io.dynamixel.bench", "servo bus latency, loop jitter, emergency-stop latency, preview fps"),
    "mirror": ("core.sources.bench", "live imitation latency and sustained input rate"),
    "sound": ("core.sound.bench", "motion-to-audio sync, envelope-to-joint latency, voice 'stop' detection"),
    "recognize": ("core.game.bench", "gesture recogniser on MSR Action3D (cross-subject) and the live spotter"),
}


def register(subparsers: argparse._SubParsersAction) -> None:
    # Listed here for `python -m core --help`; `main` below does the parsing,
    # so that a topic's stack (MuJoCo, numba, cma ...) is imported only when
    # that topic runs, not on every `python -m core` start.
    bench = subparsers.add_parser("bench", help="run a benchmark: " + ", ".join(TOPICS), add_help=False)
    bench.add_argument("topic_args", nargs=argparse.REMAINDER)
    bench.set_defaults(func=lambda args: main(args.topic_args))


def main(argv: list[str]) -> int:
    """Parse ``TOPIC [options]`` and run that topic's benchmark."""
    top = argparse.ArgumentParser(prog="python -m core bench", description=__doc__.splitlines()[0],
                                  epilog="topics:\n" + "\n".join(f"  {t:9s} {h}" for t, (_, h) in TOPICS.items()),
                                  formatter_class=argparse.RawDescriptionHelpFormatter)
    top.add_argument("topic", choices=sorted(TOPICS), metavar="TOPIC")
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in TOPICS:
        top.parse_args(argv[:1] or ["--help"])
    topic, rest = argv[0], argv[1:]
    module_name, help_text = TOPICS[topic]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        why = "module missing" if exc.name and module_name.startswith(exc.name) else f"import failed: {exc}"
        print(f"error: benchmark {topic!r} is not available ({module_name}: {why})")
        return 2
    parser = argparse.ArgumentParser(prog=f"python -m core bench {topic}", description=help_text)
    getattr(module, f"add_{topic}_bench_args")(parser)
    args = parser.parse_args(rest)
    json_out = getattr(args, "json", None)
    if json_out:    # checked before the run: a benchmark takes seconds to minutes, its figures would be lost
        from core.io.atomic import output_folder_problem

        problem = output_folder_problem(json_out)
        if problem:
            print(f"error: --json {json_out}: {problem}", file=sys.stderr)
            return 2
    return int(getattr(module, f"run_{topic}_bench")(args) or 0)
