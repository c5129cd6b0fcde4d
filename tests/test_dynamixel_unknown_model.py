"""A servo model the project has no control table for is not driven with another model's registers.

Found with a user's own robot (24 Dec): an MX-28 profile on protocol 1 was driven as an AX-12A;
torque came on and 22 goals went out before a goal outside 0..1023 stopped it; an XL430 played
with the XM430's table (its load read as the wrong quantity).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from core.errors import ServoBusError
from core.io.dynamixel.emulator import ServoEmulator
from core.io.dynamixel.sink import DynamixelSink
from core.robot import load_profile

pytestmark = pytest.mark.timeout(60)
REPO = Path(__file__).resolve().parent.parent
ROBOTS = REPO / "resources" / "robots"


def _renamed_model(tmp_path: Path, source: str, old: str, new: str) -> Path:
    text = (ROBOTS / source).read_text(encoding="utf-8")
    path = tmp_path / f"{new.lower()}.toml"
    path.write_text(text.replace(f'servo_model = "{old}"', f'servo_model = "{new}"')
                    .replace(f"[servo_models.{old}]", f"[servo_models.{new}]"), encoding="utf-8")
    return path


@pytest.mark.parametrize("source, old, new", [("bioloid.toml", "AX-12A", "MX-28"),
                                              ("xm430_arm.toml", "XM430-W350", "XL430-W250")])
def test_a_model_without_a_control_table_is_refused_by_the_sink_naming_the_profile(tmp_path, source, old, new):
    path = _renamed_model(tmp_path, source, old, new)
    profile = load_profile(path)                  # the preview and the learners may still use it
    with pytest.raises(ServoBusError, match="has no control table") as err:
        DynamixelSink("/dev/pts/0", profile)
    assert str(path) in str(err.value) and new in str(err.value) and err.value.kind == "misuse"


def test_estop_still_reads_such_a_robot_back(tmp_path):
    path = _renamed_model(tmp_path, "bioloid.toml", "AX-12A", "MX-28")
    with ServoEmulator(1, ids=range(1, 19), return_delay_us=0) as emu:
        for sid in emu.torque_states():
            emu.set_register(sid, "torque_enable", 1)
        proc = subprocess.run([sys.executable, "-m", "core", "estop", "--port", emu.device_path,
                               "--robot", str(path)], cwd=REPO, capture_output=True, text=True, timeout=40)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "verified: 18 of 18" in proc.stdout
        assert not any(emu.torque_states().values())


def test_a_protocol_the_profiles_servos_do_not_speak_is_refused_before_the_port_opens():
    with pytest.raises(ServoBusError, match="servo model AX-12A speaks protocol 1, not 2"):
        DynamixelSink("/dev/pts/0", load_profile("bioloid"), protocol=2)
