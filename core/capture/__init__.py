"""Capture layer: skeletons -> human joint angles (cleanup, filtering, live tracking).

* :mod:`core.capture.angles`: the geometry (torso frame, arm angles, lean, head yaw);
* :mod:`core.capture.cleanup`: glitch detection and gap repair;
* :mod:`core.capture.filters`: zero-phase smoothing and the One Euro filter;
* :mod:`core.capture.pipeline`: ``clip_to_angles``, ``clips_to_angles``, ``clip_to_robot``;
* :mod:`core.capture.live`: ``LiveAngleTracker`` (one frame at a time);
* :mod:`core.capture.bench`: ``python -m core bench capture``.

Conventions and figures: docs/angles.md.
"""
