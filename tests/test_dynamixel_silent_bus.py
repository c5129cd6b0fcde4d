"""A silent bus (wrong protocol or baud rate, no power) is said at once, not after every servo's waits.

With the wrong protocol on an emulator's port, ``play`` waited 18 servos x 4.25 s of patient pings,
ran past the engine's 30 s start timeout and blamed a hanging sink.
"""

from __future__ import annotations

import pytest

from core.errors import ServoBusError
from core.io.dynamixel.emulator import ServoEmulator
from core.io.dynamixel.sink import sink_for_port
from core.robot import load_profile

pytestmark = pytest.mark.timeout(120)

PROFILE = load_profile("bioloid")


def test_a_bus_where_no_servo_answers_is_named_after_one_servos_waits():
    # The servos speak protocol 2, the profile says 1 (a profile for other servos, or servos set up
    # for another protocol). Asking the sink itself for a protocol its servo model does not speak
    # is refused before the port opens (test_dynamixel_unknown_model).
    with ServoEmulator(protocol=2, ids=PROFILE.servo_ids) as emu:
        sink = sink_for_port(emu.device_path, PROFILE)
        pings = []
        real_ping = sink.bus.ping
        sink.bus.ping = lambda sid: pings.append(sid) or real_ping(sid)
        with pytest.raises(ServoBusError, match=r"no servo of robot 'bioloid' answers .*protocol 1, 1000000 baud"):
            sink.open()
        # one quick round, then only the first servo patiently (not every servo patiently)
        assert len(pings) == len(PROFILE.servo_ids) + len(sink.open_waits_ms)


def test_one_missing_servo_is_still_named():
    ids = [i for i in PROFILE.servo_ids if i != 7]
    with ServoEmulator(protocol=1, ids=ids) as emu:
        sink = sink_for_port(emu.device_path, PROFILE)
        with pytest.raises(ServoBusError, match=r"servo\(s\) 7 of robot 'bioloid' do not answer"):
            sink.open()
