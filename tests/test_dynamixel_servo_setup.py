"""The sink refuses servos that are not what the profile drives, before it writes anything.

Found by an audit (24 Dec): nothing read a servo's model number, a protocol-2 servo's operating mode
or an AX-12A's angle limits, so a servo of another model, one in velocity mode (it turns where a
goal position should hold it) or one in wheel mode (it spins) would have been driven.
"""

from __future__ import annotations

import pytest

from core.errors import ServoBusError
from core.io.dynamixel.emulator import ServoEmulator
from core.io.dynamixel.sink import DynamixelSink
from core.robot import load_profile

pytestmark = pytest.mark.timeout(60)
PATIENT = dict(open_waits_ms=(250.0, 1000.0, 3000.0), latency_ms=25.0)
WRITE = (0x03, 0x83)        # WRITE, SYNC WRITE


def _refused(emu, profile, *needles):
    sink = DynamixelSink(emu.device_path, profile, **PATIENT)
    with pytest.raises(ServoBusError) as err:
        sink.open()
    for needle in needles:
        assert needle in str(err.value), str(err.value)
    written = [p for p in emu.packets() if p.instruction in WRITE and p.servo_id != 254]
    assert not written, "nothing is written to a wrong servo (the closing torque-off broadcast aside)"
    assert not any(emu.torque_states().values())


def test_an_ax12_in_wheel_mode_is_refused():
    bioloid = load_profile("bioloid")
    with ServoEmulator(1, ids=bioloid.servo_ids, return_delay_us=0) as emu:
        emu.set_register(7, "ccw_angle_limit", 0)          # cw is 0 already: wheel mode
        _refused(emu, bioloid, "servo 7 is in wheel mode")


def test_a_servo_of_another_model_is_refused():
    bioloid = load_profile("bioloid")
    with ServoEmulator(1, ids=bioloid.servo_ids, return_delay_us=0) as emu:
        emu.set_register(3, "model_number", 29)            # an MX-28 on the bus
        _refused(emu, bioloid, "servo 3 reports model number 29, not the AX-12A's 12")


@pytest.mark.parametrize("mode, words", [(1, "velocity control"), (4, "extended position control")])
def test_a_protocol_2_servo_not_in_position_control_is_refused(mode, words):
    arm = load_profile("xm430_arm")
    with ServoEmulator(2, ids=arm.servo_ids, return_delay_us=0) as emu:
        emu.set_register(arm.servo_ids[2], "operating_mode", mode)
        _refused(emu, arm, f"servo {arm.servo_ids[2]} is in operating mode {mode} ({words})")


def test_servos_set_up_as_the_profile_says_open():
    arm = load_profile("xm430_arm")
    with ServoEmulator(2, ids=arm.servo_ids, return_delay_us=0) as emu:
        sink = DynamixelSink(emu.device_path, arm, **PATIENT)
        sink.open()
        sink.close()
