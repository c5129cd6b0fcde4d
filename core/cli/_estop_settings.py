"""What ``python -m core estop`` broadcasts with, and which of its options are usable, without numpy.

Split from :mod:`core.cli.estop` (the stop itself: broadcast, read-back, report).
Nothing here raises: every problem becomes a line that ``estop`` reports after
the broadcast, so no check costs the stop (see that module's docstring).
"""

from __future__ import annotations

import argparse

#: Bus settings when neither a flag nor the profile gives a usable one: the Bioloid's (AX-12A factory speed).
DEFAULT_BAUDRATE = 1_000_000
#: The protocols broadcast on when the protocol is not known: a servo ignores the other protocol's packet.
UNKNOWN_PROTOCOLS = (1, 2)
#: The speeds broadcast at when no robot is named (after the port's current speed, which a program
#: driving the robot has set): the AX/MX protocol-1 default and the X series' factory default.
UNKNOWN_BAUDRATES = (1_000_000, 57_600)

#: Largest profile read before the broadcast (core.io.input_limits.MAX_PROFILE_BYTES, which imports numpy).
MAX_PROFILE_BYTES = 1 << 20


def parse_protocol(value: object) -> int | None:
    """``value`` as Dynamixel protocol 1 or 2.

    Parameters
    ----------
    value : object
        A flag's text (``"1"``, ``"2.0"``) or a profile's number (``1.0``).

    Returns
    -------
    int or None
        1 or 2; None when ``value`` is neither.
    """
    if isinstance(value, bool):         # TOML true is no protocol, though float(True) == 1.0
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return int(number) if number in (1.0, 2.0) else None


def parse_baudrate(value: object) -> int | None:
    """``value`` as a baud rate the port can be set to.

    Parameters
    ----------
    value : object
        A flag's text (``"1000000"``) or a profile's number.

    Returns
    -------
    int or None
        The rate; None when it is not a whole number with a termios speed
        (0, negative, ``"x"``, 1234).
    """
    from core.io.dynamixel.raw_stop import has_termios_speed

    if isinstance(value, bool):
        return None
    if isinstance(value, float):        # 1000000.0 in a profile still names a speed
        value = int(value) if value.is_integer() else None
    try:
        baud = int(value)
    except (TypeError, ValueError):
        return None
    return baud if has_termios_speed(baud) else None


def check_readback_options(args: argparse.Namespace) -> list[str]:
    """Turn ``--timeout-ms``/``--verify-s`` into numbers; one line per unusable one or unrecognized argument.

    None of these blocks the broadcast: :func:`run` reports them after it.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line (``timeout_ms`` and ``verify_s`` as given).

    Returns
    -------
    list of str
        Empty when the read-back can run as asked (``args`` then holds floats).
    """
    problems = []
    for flag, value in (("--timeout-ms", args.timeout_ms), ("--verify-s", args.verify_s)):
        number = _non_negative(value)
        if number is None:
            problems.append(f"{flag} must be a number >= 0, got {value!r}")
        else:
            setattr(args, flag[2:].replace("-", "_"), number)
    extra = getattr(args, "unrecognized", None)
    if extra:
        problems.append(f"unrecognized arguments: {' '.join(extra)}")
    return problems


def _non_negative(value: object) -> float | None:
    """``value`` as a finite number >= 0 (NaN and infinity are no duration), or None."""
    import math

    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) and number >= 0 else None


def bus_settings(robot: str | None, protocol: object,
                 baudrate: int | None) -> tuple[tuple[int, ...], tuple[int, ...], str, list[str]]:
    """The broadcast's protocols and baud rates, said in words, and the problems found; never raises.

    Reads the profile TOML the way :func:`core.robot.load_profile` finds it,
    without numpy; the full validation runs later, with the read-back. With no
    robot named, the bus is not known: the broadcast goes out on both protocols
    and at every speed of :data:`UNKNOWN_BAUDRATES` (flags still pin either);
    ``estop`` adds the port's current speed, first. Until 24 Dec no robot meant
    the Bioloid's protocol 1 at 1 Mbps, and a protocol-2 robot kept its torque.

    Parameters
    ----------
    robot : str or None
        Profile name or TOML path; None: not named.
    protocol : object
        ``--protocol`` as given (None: the profile's).
    baudrate : int or None
        ``--baudrate``, already checked by :func:`parse_baudrate` (None: the profile's).

    Returns
    -------
    tuple
        (protocols to broadcast on, baud rates (the first is the read-back's),
        "protocol 1 at 1000000 baud (AX-12A)" or what was assumed, one line per
        problem with the flags or the profile).
    """
    problems: list[str] = []
    if robot is None:
        if protocol is not None:
            protocols, proto_text = _choose_protocol(protocol, None, "", problems)
        else:
            protocols, proto_text = UNKNOWN_PROTOCOLS, "protocols 1 and 2 (no --robot)"
        bauds = (baudrate,) if baudrate is not None else UNKNOWN_BAUDRATES
        baud_text = " and ".join(str(b) for b in bauds) + " baud"
        return protocols, bauds, f"{proto_text} at {baud_text}", problems
    head, where = _profile_head(robot, problems)
    protocols, proto_text = _choose_protocol(protocol, head, where, problems)
    baud, baud_text = _choose_baudrate(baudrate, head, where, problems)
    model = str(head.get("servo_model", "")) if head is not None and protocol is None else ""
    words = f"{proto_text} at {baud_text}" + (f" ({model})" if model and len(protocols) == 1 else "")
    return protocols, (baud,), words, problems


def _profile_head(robot: str, problems: list[str]) -> tuple[dict | None, str]:
    """The profile's ``[robot]`` table (None when unreadable, with the reason added to ``problems``)."""
    import tomllib
    from pathlib import Path

    path = Path(robot)
    if not path.suffix and not path.exists():
        path = Path(__file__).resolve().parents[2] / "resources" / "robots" / f"{robot}.toml"
    try:
        if not path.is_file():          # a FIFO or a device would block or never end
            raise OSError("no such file" if not path.exists() else "not a regular file")
        with open(path, "rb") as f:
            raw = f.read(MAX_PROFILE_BYTES + 1)
        if len(raw) > MAX_PROFILE_BYTES:
            raise ValueError(f"larger than {MAX_PROFILE_BYTES} bytes")
        data = tomllib.loads(raw.decode("utf-8"))
    except (OSError, ValueError, RecursionError) as exc:   # ValueError: bad UTF-8, bad TOML
        problems.append(f"{path}: cannot read robot profile ({exc})")
        return None, str(path)
    head = data.get("robot")
    if not isinstance(head, dict):
        problems.append(f"{path}: missing [robot] table")
        return None, str(path)
    return head, str(path)


def _choose_protocol(flag: object, head: dict | None, where: str,
                     problems: list[str]) -> tuple[tuple[int, ...], str]:
    """The protocols to broadcast on: the flag's, else the profile's, else both (unknown)."""
    if flag is not None:
        proto = parse_protocol(flag)
        if proto is not None:
            return (proto,), f"protocol {proto}"
        problems.append(f"--protocol must be 1 or 2, got {flag!r}")
        return UNKNOWN_PROTOCOLS, "protocols 1 and 2 (protocol unknown)"
    if head is None:
        return UNKNOWN_PROTOCOLS, "protocols 1 and 2 (protocol unknown)"
    proto = parse_protocol(head.get("protocol"))
    if proto is not None:
        return (proto,), f"protocol {proto}"
    problems.append(f"{where}: [robot] field 'protocol' must be 1.0 or 2.0, got {_given(head, 'protocol')}")
    return UNKNOWN_PROTOCOLS, "protocols 1 and 2 (protocol unknown)"


def _choose_baudrate(flag: int | None, head: dict | None, where: str, problems: list[str]) -> tuple[int, str]:
    """The baud rate: the (checked) flag's, else the profile's, else :data:`DEFAULT_BAUDRATE`."""
    if flag is not None:
        return flag, f"{flag} baud"
    if head is not None:
        baud = parse_baudrate(head.get("baudrate"))
        if baud is not None:
            return baud, f"{baud} baud"
        problems.append(f"{where}: [robot] field 'baudrate' must be a serial port speed, "
                        f"got {_given(head, 'baudrate')}")
    return DEFAULT_BAUDRATE, f"{DEFAULT_BAUDRATE} baud (the Bioloid default)"


def _given(table: dict, key: str) -> str:
    """How a profile field was given, for an error line."""
    return repr(table[key]) if key in table else "nothing (missing)"
