"""Labels, units and help text for a learner's settings, read from the settings dataclass's
own numpy docstring (its ``Attributes`` or ``Parameters`` section, and those of its bases).

No Qt here. The docstrings are parsed with ``docstring_parser`` (numpydoc style,
grouped names such as ``f_min_hz, f_max_hz : float`` included) rather than by
hand. The help shown is what the core documents, so a form can never describe a
field differently from the code that uses it.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass

import docstring_parser

#: Name suffix -> unit shown in the label.
_SUFFIX_UNITS = {"_hz": "Hz", "_s": "s", "_deg": "deg", "_pct": "%", "_ms": "ms"}
#: A unit written in the description, e.g. "(s)", "(1/s)", "(Hz)", "(rad)".
_UNIT_IN_TEXT = re.compile(r"\((1/s|s|Hz|rad|deg|degrees|ms|%)\)")


@dataclass(frozen=True)
class FieldHelp:
    """What a form shows for one settings field."""

    name: str
    label: str       # e.g. "goal step (s)"
    unit: str        # "s", "Hz", "count", "no unit" (a weight, a factor) ...
    tooltip: str     # the docstring's description, with the field name and default


class MissingHelpError(ValueError):
    """A settings field has no description in its dataclass's docstring."""


def _descriptions(cls: type) -> dict[str, str]:
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):        # a subclass's text wins over its base's
        if not dataclasses.is_dataclass(klass) or not klass.__dict__.get("__doc__"):
            continue
        parsed = docstring_parser.parse(klass.__doc__, docstring_parser.DocstringStyle.NUMPYDOC)
        for param in parsed.params:
            names = [n.strip() for n in param.arg_name.split(",")]
            text = " ".join((param.description or "").split())
            parts = _split_grouped(text, len(names))
            for name, part in zip(names, parts):
                out[name] = part
    return out


def _split_grouped(text: str, n: int) -> list[str]:
    """``b, d : "Discrete part stiffness and soft-start rate (1/s)."`` -> one text per name.

    A grouped description "X and Y (unit)" is split at " and " when that gives one part per
    name; otherwise every name gets the whole text (e.g. "Frequency search range").
    """
    if n == 1:
        return [text]
    unit = _UNIT_IN_TEXT.search(text)
    core = _UNIT_IN_TEXT.sub("", text).strip().rstrip(".").strip()
    parts = [p.strip() for p in core.split(" and ")]
    if len(parts) == n:
        suffix = f" ({unit.group(1)})" if unit else ""
        return [p[:1].upper() + p[1:] + suffix + "." for p in parts]
    return [text] * n


def _unit(name: str, text: str, value: object) -> str:
    for suffix, unit in _SUFFIX_UNITS.items():
        if name.endswith(suffix):
            return unit
    m = _UNIT_IN_TEXT.search(text)
    if m:
        return {"degrees": "deg"}.get(m.group(1), m.group(1))
    if isinstance(value, bool):
        return ""
    if isinstance(value, int):
        return "count"
    return "no unit"   # a plain number: a weight, a share, a factor


def _label(name: str, text: str, unit: str) -> str:
    words = name
    for suffix in _SUFFIX_UNITS:
        if words.endswith(suffix):
            words = words[: -len(suffix)]
    words = words.replace("_", " ")
    if len(name) <= 2:
        # One-letter model constants (a, b, c, d, dt): their description names them.
        first = re.split(r"[.,;(]| of ", text)[0].strip()
        words = f"{first[:1].lower() + first[1:]} {name}" if first else name
    return f"{words} ({unit})" if unit else words


def settings_help(settings: object) -> dict[str, FieldHelp]:
    """One :class:`FieldHelp` per field of the settings dataclass instance ``settings``.

    Raises
    ------
    MissingHelpError
        A field is not described in the dataclass's (or a base's) docstring.
    """
    cls = type(settings)
    texts = _descriptions(cls)
    out = {}
    for f in dataclasses.fields(cls):
        text = texts.get(f.name)
        if not text:
            raise MissingHelpError(f"{cls.__name__}.{f.name} has no description in the docstring "
                                   f"(an 'Attributes' entry '{f.name} : type')")
        value = getattr(settings, f.name)
        unit = _unit(f.name, text, value)
        default = f.default if f.default is not dataclasses.MISSING else value
        tooltip = f"<b>{f.name}</b> (default {default!r}{', ' + unit if unit else ''})<br>{text}"
        out[f.name] = FieldHelp(f.name, _label(f.name, text, unit), unit, tooltip)
    return out
