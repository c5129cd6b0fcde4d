"""How the playback engine builds a player from a learned motion by default.

:func:`default_player_factory` turns a learned motion into a
:class:`core.upg.player.MotionPlayer` in profile joint order; it is the
default ``player_factory`` of :class:`~core.playback.engine.PlaybackEngine`
(called by ``play`` in the caller's thread). Separate from the engine because
it is the one place the playback package imports the learning side
(:mod:`core.upg`), and only when a motion is played; the engine takes any
factory (tests and offline runs pass their own).
"""

from __future__ import annotations

from typing import Any

from core.playback.commands import PlaybackError
from core.robot import RobotProfile


def default_player_factory(motion: Any, profile: RobotProfile, loop: bool) -> Any:
    """Build a :class:`core.upg.player.MotionPlayer` for ``motion`` in profile joint order.

    Joints the motion does not model hold the profile's rest pose.
    """
    try:
        from core.upg.player import MotionPlayer
    except ImportError as exc:
        raise PlaybackError(f"cannot play a learned motion: core.upg.player is not available ({exc})") from None
    return MotionPlayer(motion, joint_names=profile.joint_names, loop=loop,
                        rest=dict(zip(profile.joint_names, profile.rest_deg.tolist())),
                        max_speed_dps=profile.max_speed_dps)
