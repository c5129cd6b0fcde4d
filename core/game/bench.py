"""``python -m core bench recognize DATA``: the recogniser on MSR Action3D, cross-subject, and the spotter.

Accuracy on all 20 actions and on the subsets AS1-AS3 (each subset learned on
its own, as in Li et al. 2010), the confusion matrix of the 20-action model,
the training time of the whole vocabulary and the per-clip classification
time, all through :class:`~core.game.recogniser.GestureRecogniser` (what the
game uses). Every test clip is counted.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from core.game.dataset import MSR_SUBSETS, LabelledTake, load_msr_folder, msr_label
from core.game.recogniser import GestureRecogniser


def _subjects(text: str) -> list[int]:
    try:
        out = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"subjects must be comma-separated integers, got {text!r}") from None
    if not out:
        raise argparse.ArgumentTypeError("no subjects given")
    return out


def add_recognize_bench_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("data", type=Path, help="folder of MSR Action3D skeleton files (training subjects)")
    parser.add_argument("--train-subjects", type=_subjects, default=[1, 3, 5], metavar="LIST")
    parser.add_argument("--test-subjects", type=_subjects, default=[2, 4], metavar="LIST")
    parser.add_argument("--test-dir", type=Path, default=None,
                        help="a second folder of MSR files for the test subjects (default: DATA)")
    parser.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the figures as JSON")
    parser.add_argument("--no-spotting", action="store_true", help="skip the live spotter on the demo stream")


def evaluate(train: list[LabelledTake], test: list[LabelledTake], labels: list[str] | None = None) -> dict:
    """Fit on ``train`` (only ``labels`` if given), classify every ``test`` take of those labels.

    Returns
    -------
    dict
        ``accuracy``, ``train_time_s``, ``classify_ms`` and ``classify_cpu_ms``
        (wall and process CPU time, lists, one per test clip), ``labels``, ``confusion`` (rows true, columns predicted),
        ``n_train``, ``n_test``, ``n_parameters``.
    """
    if labels is not None:
        train = [t for t in train if t.label in labels]
        test = [t for t in test if t.label in labels]
    rec = GestureRecogniser().fit([(t.label, t.clip) for t in train])
    classes = list(rec.classes)
    conf = np.zeros((len(classes), len(classes)), dtype=int)
    times, cpu = [], []
    correct = 0
    for t in test:
        t0, c0 = time.perf_counter(), time.process_time()
        got = rec.classify(t.clip)
        times.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
        correct += got.name == t.label
        if t.label in classes:
            conf[classes.index(t.label), classes.index(got.name)] += 1
    return {"accuracy": correct / max(1, len(test)), "train_time_s": rec.train_time_s, "classify_ms": times, "classify_cpu_ms": cpu,
            "labels": classes, "confusion": conf.tolist(), "n_train": len(train), "n_test": len(test),
            "n_parameters": rec.n_parameters}


def run_recognize_bench(args: argparse.Namespace) -> int:
    train = load_msr_folder(args.data, args.train_subjects)
    test = load_msr_folder(args.test_dir or args.data, args.test_subjects)
    print(f"recognize: {len(train)} training takes (subjects {args.train_subjects}), {len(test)} test takes "
          f"(subjects {args.test_subjects}) from {args.test_dir or args.data}")
    full = evaluate(train, test)
    subsets = {name: evaluate(train, test, [msr_label(a) for a in ids]) for name, ids in MSR_SUBSETS.items()}
    print(f"all 20 actions: {100 * full['accuracy']:.1f} % of {full['n_test']} clips; model holds "
          f"{full['n_parameters']} numbers, fitted on {full['n_train']} takes")
    for name, r in subsets.items():
        print(f"{name}: {100 * r['accuracy']:.1f} % of {r['n_test']} clips")
    mean_as = float(np.mean([r["accuracy"] for r in subsets.values()]))
    print(f"mean AS1-AS3: {100 * mean_as:.1f} %")
    ms = np.asarray(full["classify_ms"])
    print(f"training (whole vocabulary): {full['train_time_s']:.2f} s; classification per clip: median "
          f"{np.median(ms):.2f} ms, p95 {np.percentile(ms, 95):.2f} ms (CPU time median "
          f"{np.median(full['classify_cpu_ms']):.2f} ms: the rest is waiting for a core on a loaded machine)")
    print("confusion (rows: true, columns: predicted):")
    labels = full["labels"]
    print("     " + " ".join(l[1:] for l in labels))
    for lab, row in zip(labels, full["confusion"]):
        print(f"{lab}  " + " ".join(f"{v:2d}" if v else " ." for v in row))
    out = {"accuracy_all": full["accuracy"], "accuracy_as1": subsets["AS1"]["accuracy"],
           "accuracy_as2": subsets["AS2"]["accuracy"], "accuracy_as3": subsets["AS3"]["accuracy"],
           "train_time_s": full["train_time_s"], "classify_ms_median": float(np.median(ms)),
           "spotting": None}
    if not args.no_spotting:
        from core.game.spot_bench import spotting_figures

        figures = spotting_figures(print_fn=print)
        out["spotting"] = {k: figures[k] for k in ("detected", "missed", "false_per_min", "latency_ms_median",
                                                   "null_false", "null_minutes")}
    if args.json is not None:
        from core.io.atomic import atomic_write_text

        atomic_write_text(args.json, json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0
