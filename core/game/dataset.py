"""Labelled gesture takes from a dataset folder (MSR Action3D file names carry the labels)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from core.errors import UPGError
from core.io.msr import read_msr
from core.skeleton import SkeletonClip

#: The action subsets of Li et al. 2010 (the usual MSR Action3D protocol).
MSR_SUBSETS: dict[str, tuple[int, ...]] = {
    "AS1": (2, 3, 5, 6, 10, 13, 18, 20),
    "AS2": (1, 4, 7, 8, 9, 11, 12, 14),
    "AS3": (6, 14, 15, 16, 17, 18, 19, 20),
}
#: MSR Action3D action names by id.
MSR_ACTIONS: dict[int, str] = dict(enumerate((
    "high arm wave", "horizontal arm wave", "hammer", "hand catch", "forward punch", "high throw",
    "draw x", "draw tick", "draw circle", "hand clap", "two hand wave", "side boxing", "bend",
    "forward kick", "side kick", "jogging", "tennis swing", "tennis serve", "golf swing",
    "pick up and throw"), start=1))


@dataclass(frozen=True)
class LabelledTake:
    """One take of a dataset: its class label (``a01`` ...), subject, execution and clip."""

    label: str
    action: int
    subject: int
    execution: int
    clip: SkeletonClip


def msr_label(action: int) -> str:
    """Class label of an MSR action id: ``a01`` ... ``a20``."""
    return f"a{action:02d}"


def load_msr_folder(folder: str | Path, subjects: Iterable[int] | None = None) -> list[LabelledTake]:
    """Read every ``aAA_sSS_eEE_skeleton3D.txt`` in a folder, optionally only some subjects.

    Raises
    ------
    UPGError
        The folder does not exist or holds no MSR files for those subjects;
        a malformed file raises :class:`~core.errors.InputFormatError` naming it.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise UPGError(f"{folder}: not a folder of MSR Action3D skeleton files")
    wanted = None if subjects is None else set(subjects)
    takes = []
    for path in sorted(folder.glob("a*_s*_e*_skeleton3D.txt")):
        m = re.match(r"a\d+_s(\d+)_e\d+_skeleton3D\.txt$", path.name)
        if m is None or (wanted is not None and int(m.group(1)) not in wanted):
            continue
        clip = read_msr(path)
        meta = clip.meta
        takes.append(LabelledTake(msr_label(meta["action"]), meta["action"], meta["subject"],
                                  meta["execution"], clip))
    if not takes:
        which = "" if wanted is None else f" for subjects {sorted(wanted)}"
        raise UPGError(f"{folder}: no MSR Action3D skeleton files (aAA_sSS_eEE_skeleton3D.txt){which}")
    return takes
