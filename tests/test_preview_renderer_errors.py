"""A frame too large for the GL backend says so, instead of advising another backend."""

from __future__ import annotations

import pytest

from core.io.mujoco_preview import MujocoPreview, PreviewError
from core.robot import load_profile


def test_a_frame_too_large_is_named_as_such():
    preview = MujocoPreview(load_profile("bioloid"), width=20000, height=20000)
    try:
        with pytest.raises(PreviewError, match="20000x20000 pixels.*the frame size is too large") as info:
            preview.render()
        assert "MUJOCO_GL=egl" not in str(info.value)
    finally:
        preview.close()
