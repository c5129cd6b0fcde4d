"""Dynamixel servo bus (dynamixel_sdk), its playback sink, and a servo emulator on a pty.

See ``docs/servos.md``. Import the pieces from their modules:
:mod:`.bus` (ServoBus; with :mod:`.bus_transport`, :mod:`.bus_status`,
:mod:`.bus_torque_off`), :mod:`.sink` (DynamixelSink; with :mod:`.sink_status`, :mod:`.sink_survey`), :mod:`.emulator`
(ServoEmulator), :mod:`.status` (ServoStatus, alarms, DynamixelError),
:mod:`.control_tables`, :mod:`.ports`, :mod:`.bench`.
"""
