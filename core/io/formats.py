"""One entry point for every recorded skeleton source: files by format, and ``demo://``.

``load_skeleton(path_or_url, fmt="auto")``:

* ``fmt="msr"``: MSR Action3D text (:mod:`core.io.msr`);
* ``fmt="bvh"``: BVH motion capture (:mod:`core.io.bvh`);
* ``fmt="csv"``: the project's skeleton CSV (:mod:`core.io.skeleton_csv`);
* ``fmt="auto"``: by extension (``.bvh``, ``.csv``), otherwise by content:
  first word ``HIERARCHY`` = BVH, first line four numbers = MSR, a header
  starting with ``time`` (after ``#`` comments) = CSV;
* ``demo://`` or ``demo://?seconds=20&seed=0&fps=30&noise=0.006&lost=0.005&glitches=1``:
  the built-in demo performer (:mod:`core.demo`); every option is optional.

Anything else raises :class:`~core.errors.InputFormatError` with a message
that says what was expected.
"""

from __future__ import annotations

from pathlib import Path
from urllib.parse import parse_qsl, urlsplit

from core.errors import InputFormatError
from core.skeleton import SkeletonClip

FORMATS: tuple[str, ...] = ("auto", "msr", "bvh", "csv")
DEMO_SCHEME = "demo://"
#: demo:// option -> (DemoPerformer keyword, type).
_DEMO_OPTIONS = {
    "seconds": ("seconds", float),
    "seed": ("seed", int),
    "fps": ("fps", float),
    "noise": ("noise_m", float),
    "lost": ("lost_rate", float),
    "glitches": ("glitches", lambda s: {"1": True, "true": True, "0": False, "false": False}[s.lower()]),
}


def is_demo_url(text: str) -> bool:
    """True for ``demo://...`` addresses."""
    return text.strip().lower().startswith(DEMO_SCHEME)


def demo_options(url: str) -> dict:
    """DemoPerformer keyword arguments from a ``demo://?key=value&...`` address.

    Raises
    ------
    InputFormatError
        Unknown option or a value of the wrong type.
    """
    parts = urlsplit(url.strip())
    if parts.netloc or parts.path not in ("", "/"):
        raise InputFormatError(f"a demo address is 'demo://' or 'demo://?seconds=20&seed=0', not {url!r}", url)
    kwargs: dict = {}
    for key, value in parse_qsl(parts.query, keep_blank_values=True, strict_parsing=False):
        if key not in _DEMO_OPTIONS:
            raise InputFormatError(f"unknown demo option {key!r}; known: {', '.join(_DEMO_OPTIONS)}", url)
        name, convert = _DEMO_OPTIONS[key]
        try:
            kwargs[name] = convert(value)
        except (ValueError, KeyError):
            raise InputFormatError(f"demo option {key}={value!r} is not a valid value", url) from None
    return kwargs


def detect_format(path: str | Path) -> str:
    """Guess a skeleton file's format: ``"msr"``, ``"bvh"`` or ``"csv"``.

    Raises
    ------
    InputFormatError
        Missing file, or content that fits none of the formats.
    """
    path = Path(path)
    if not path.is_file():
        raise InputFormatError("file not found" if not path.exists() else "not a regular file", path)
    suffix = path.suffix.lower()
    if suffix in (".bvh", ".csv"):
        return suffix[1:]
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096).decode("utf-8", errors="replace").lstrip("\ufeff")
    except OSError as exc:
        raise InputFormatError(f"cannot read ({exc.strerror or exc})", path) from None
    lines = [ln.strip() for ln in head.splitlines()]
    first = next((ln for ln in lines if ln), "")
    if not first:
        raise InputFormatError("empty file: cannot tell its format", path, 1)
    if first.split()[0].upper() == "HIERARCHY":
        return "bvh"
    fields = first.split()
    if len(fields) == 4 and all(_is_number(f) for f in fields):
        return "msr"
    header = next((ln for ln in lines if ln and not ln.startswith("#")), "")
    if header.split(",")[0].strip().lower() == "time":
        return "csv"
    raise InputFormatError(
        f"unknown skeleton format (first line {first[:60]!r}): expected BVH ('HIERARCHY'), MSR text "
        "('x y z c' per line) or skeleton CSV ('time,<joint>_x,...'); give --format to force one", path, 1)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def load_skeleton(path_or_url: str | Path, fmt: str = "auto", scale: float | None = None,
                  joint_map: dict[str, str] | None = None, up: str = "auto") -> SkeletonClip:
    """Load a skeleton clip from a file or a ``demo://`` address.

    Parameters
    ----------
    path_or_url : str or Path
    fmt : {"auto", "msr", "bvh", "csv"}
        Ignored for ``demo://`` addresses.
    scale : float, optional
        BVH only: metres per file unit (default: guessed).
    joint_map : dict, optional
        BVH only: canonical role -> joint name, overriding the name matching
        (:func:`core.rig_names.load_joint_map`).
    up : {"auto", "y", "z"}
        BVH only: the file's up axis (default: detected).

    Returns
    -------
    SkeletonClip

    Raises
    ------
    InputFormatError
        Unknown format, missing file, or malformed content (naming file and line).
    """
    text = str(path_or_url)
    if is_demo_url(text):
        from core.demo import DemoPerformer

        try:
            return DemoPerformer(**demo_options(text)).clip()
        except ValueError as exc:
            if isinstance(exc, InputFormatError):
                raise
            raise InputFormatError(str(exc), text) from None
    fmt = fmt.lower()
    if fmt not in FORMATS:
        raise InputFormatError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}", text)
    path = Path(text)
    if fmt == "auto":
        fmt = detect_format(path)
    elif not path.is_file():
        raise InputFormatError("file not found" if not path.exists() else "not a regular file", path)
    if fmt == "msr":
        from core.io.msr import read_msr

        return read_msr(path)
    if fmt == "bvh":
        from core.io.bvh import read_bvh

        return read_bvh(path, scale=scale, joint_map=joint_map, up=up)
    from core.io.skeleton_csv import read_skeleton_csv

    return read_skeleton_csv(path)


def save_skeleton(clip: SkeletonClip, path: str | Path, fmt: str = "auto") -> None:
    """Write a clip as skeleton CSV, MSR text (Kinect v1 only) or BVH (clips read from BVH only).

    Parameters
    ----------
    clip : SkeletonClip
    path : str or Path
    fmt : {"auto", "msr", "bvh", "csv"}
        ``auto``: ``.bvh`` -> BVH, ``.txt`` -> MSR, anything else -> CSV.
    """
    fmt = fmt.lower()
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    if fmt == "auto":
        fmt = {".bvh": "bvh", ".txt": "msr"}.get(Path(path).suffix.lower(), "csv")
    if fmt == "msr":
        from core.io.msr import write_msr

        write_msr(clip, path)
    elif fmt == "bvh":
        from core.io.bvh import write_bvh

        write_bvh(clip, path)
    else:
        from core.io.skeleton_csv import write_skeleton_csv

        write_skeleton_csv(clip, path)


def add_formats_bench_args(parser) -> None:
    """Arguments of ``python -m core bench formats [DATA_DIR]``."""
    parser.add_argument("data_dir", nargs="?", default=None, metavar="DATA_DIR",
                        help="folder of MSR *_skeleton3D.txt files to load (optional)")
    parser.add_argument("--bvh-frames", type=int, default=6000, help="frames of the synthetic BVH (default 6000)")
    parser.add_argument("--repeat", type=int, default=3,
                        help="runs per measurement; the median is shown, every run counted (default 3)")


def run_formats_bench(args) -> int:
    """Time the readers and writers and the demo performer; print one line each."""
    import tempfile
    import time

    import numpy as np

    from core.demo import DemoPerformer
    from core.io.bvh import BvhData, BvhJoint, forward_kinematics, read_bvh, read_bvh_data, write_bvh
    from core.io.skeleton_csv import read_skeleton_csv, write_skeleton_csv
    from core.io.trajectory_csv import read_trajectory_csv, write_trajectory_csv

    def median_of_runs(fn) -> float:
        # The median of every run (it was the best of them: a figure must count every trial).
        times = []
        for _ in range(max(1, args.repeat)):
            start = time.perf_counter()
            fn()
            times.append(time.perf_counter() - start)
        return float(np.median(times))

    demo_s = median_of_runs(lambda: (lambda p: (p.clip(), p.true_angles()))(DemoPerformer(seed=0)))
    print(f"demo performer: 20 s clip (600 frames) + ground truth in {demo_s * 1e3:.1f} ms")
    rng = np.random.default_rng(0)
    # A CMU-sized tree: 31 joints (root with 6 channels, the rest ZYX), a chain of 5 per limb.
    joints = [BvhJoint("Hips", -1, np.zeros(3), ("Xposition", "Yposition", "Zposition",
                                                   "Zrotation", "Yrotation", "Xrotation"))]
    for limb in range(6):
        parent = 0
        for k in range(5):
            joints.append(BvhJoint(f"limb{limb}_{k}", parent, rng.normal(0, 3, 3),
                                   ("Zrotation", "Yrotation", "Xrotation")))
            parent = len(joints) - 1
    n = max(1, args.bvh_frames)
    motion = rng.normal(0, 20, (n, 6 + 3 * (len(joints) - 1)))
    with tempfile.TemporaryDirectory() as tmp:
        bvh_path = f"{tmp}/bench.bvh"
        write_bvh(BvhData(joints=joints, frame_time=1 / 120, motion=motion), bvh_path)
        read_s = median_of_runs(lambda: read_bvh(bvh_path, scale=0.01))
        data = read_bvh_data(bvh_path)
        fk_s = median_of_runs(lambda: forward_kinematics(data, 0.01))
        print(f"BVH read (parse + FK), {n} frames x {len(joints)} joints: {read_s:.3f} s = "
              f"{n / read_s:,.0f} frames/s; FK alone {n / fk_s:,.0f} frames/s")
        perf = DemoPerformer(seed=0)
        clip, truth = perf.clip(), perf.true_angles()
        skel_path, traj_path = f"{tmp}/s.csv", f"{tmp}/t.csv"
        w_s = median_of_runs(lambda: write_skeleton_csv(clip, skel_path))
        r_s = median_of_runs(lambda: read_skeleton_csv(skel_path))
        print(f"skeleton CSV, {clip.n_frames} frames x 20 joints: write {w_s * 1e3:.1f} ms, read {r_s * 1e3:.1f} ms")
        w_s = median_of_runs(lambda: write_trajectory_csv(truth, traj_path))
        r_s = median_of_runs(lambda: read_trajectory_csv(traj_path))
        print(f"trajectory CSV, {truth.n_frames} x {len(truth.joints)}: write {w_s * 1e3:.1f} ms, "
              f"read {r_s * 1e3:.1f} ms")
    if args.data_dir:
        files = sorted(Path(args.data_dir).glob("*_skeleton3D.txt"))
        if not files:
            raise InputFormatError("no *_skeleton3D.txt files here", args.data_dir)
        start = time.perf_counter()
        frames = sum(load_skeleton(f).n_frames for f in files)
        took = time.perf_counter() - start
        print(f"MSR: {len(files)} files, {frames} frames in {took:.2f} s = {frames / took:,.0f} frames/s")
    return 0
