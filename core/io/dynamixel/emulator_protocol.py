"""Dynamixel packet framing for the emulator, written from the protocol spec.

Deliberately independent of ``dynamixel_sdk`` (own checksum, CRC-16 and byte
stuffing), so that tests of the SDK against the emulator check the SDK's bytes
against a second implementation, not against itself.

Protocol 1.0:  FF FF ID LEN INST PARAMS... CHK,  CHK = ~(ID+LEN+INST+PARAMS) & FF,
               LEN = number of params + 2.
Protocol 2.0:  FF FF FD 00 ID LEN_L LEN_H INST PARAMS... CRC_L CRC_H,
               LEN = stuffed(INST+PARAMS) + 2, CRC-16 (poly 0x8005, MSB first,
               init 0) over every byte before the CRC; inside INST..PARAMS
               every FF FF FD is sent as FF FF FD FD.
"""

from __future__ import annotations

from dataclasses import dataclass

BROADCAST_ID = 0xFE

# Instructions (both protocols unless noted).
PING, READ, WRITE, REG_WRITE, ACTION, FACTORY_RESET = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
REBOOT = 0x08                 # 2.0
STATUS = 0x55                 # 2.0: the instruction byte of a status packet
SYNC_READ = 0x82              # 2.0
SYNC_WRITE = 0x83
BULK_READ = 0x92

# A partial packet that gets no more bytes for this long is garbage: drop a
# byte and look for the next header (a real servo's receiver does the same).
STALL_S = 0.02


def _make_crc_table() -> list[int]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


_CRC_TABLE = _make_crc_table()


def crc16(data: bytes) -> int:
    """Dynamixel protocol 2.0 CRC-16 of ``data``."""
    crc = 0
    for b in data:
        crc = ((crc << 8) ^ _CRC_TABLE[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def p1_checksum(body: bytes) -> int:
    """Protocol 1.0 checksum of ID..last parameter."""
    return ~sum(body) & 0xFF


def stuff(region: bytes) -> bytes:
    """Protocol 2.0 byte stuffing: FF FF FD -> FF FF FD FD inside INST..PARAMS."""
    out = bytearray()
    for b in region:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(region: bytes) -> bytes:
    """Inverse of :func:`stuff`."""
    out = bytearray()
    i = 0
    while i < len(region):
        b = region[i]
        out.append(b)
        if (b == 0xFD and i + 1 < len(region) and region[i + 1] == 0xFD
                and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF):
            i += 1          # skip the stuffed FD
        i += 1
    return bytes(out)


def p1_packet(servo_id: int, inst_or_error: int, params: bytes = b"") -> bytes:
    """One protocol 1.0 packet (instruction or status: same layout)."""
    body = bytes([servo_id, len(params) + 2, inst_or_error]) + bytes(params)
    return b"\xff\xff" + body + bytes([p1_checksum(body)])


def p2_packet(servo_id: int, instruction: int, params: bytes = b"") -> bytes:
    """One protocol 2.0 packet; a status packet is ``instruction=STATUS`` with the error byte first in params."""
    region = stuff(bytes([instruction]) + bytes(params))
    length = len(region) + 2
    head = bytes([0xFF, 0xFF, 0xFD, 0x00, servo_id, length & 0xFF, length >> 8]) + region
    crc = crc16(head)
    return head + bytes([crc & 0xFF, crc >> 8])


def p2_status(servo_id: int, error: int, params: bytes = b"") -> bytes:
    return p2_packet(servo_id, STATUS, bytes([error]) + bytes(params))


@dataclass(frozen=True)
class Packet:
    """One complete packet taken off the wire."""

    time: float              # time.monotonic() when its last byte was read
    raw: bytes               # exactly as received
    servo_id: int
    instruction: int
    params: bytes            # unstuffed
    valid: bool              # checksum / CRC correct


class PacketParser:
    """Incremental parser: feed bytes as they arrive, get complete packets."""

    def __init__(self, protocol: int):
        if protocol not in (1, 2):
            raise ValueError(f"protocol must be 1 or 2, got {protocol}")
        self.protocol = protocol
        self._buf = bytearray()
        self._pending_since: float | None = None

    def feed(self, data: bytes, now: float) -> list[Packet]:
        self._buf.extend(data)
        out: list[Packet] = []
        while True:
            pkt = self._next(now)
            if pkt is None:
                break
            out.append(pkt)
        if not self._buf:
            self._pending_since = None
        elif self._pending_since is None:
            self._pending_since = now
        return out

    def expire(self, now: float) -> list[Packet]:
        """Drop a stalled partial packet's first byte and re-parse."""
        if self._pending_since is not None and now - self._pending_since > STALL_S and self._buf:
            del self._buf[0]
            self._pending_since = now
            return self.feed(b"", now)
        return []

    @property
    def pending(self) -> bool:
        return bool(self._buf)

    def _next(self, now: float) -> Packet | None:
        buf = self._buf
        header = b"\xff\xff" if self.protocol == 1 else b"\xff\xff\xfd\x00"
        idx = buf.find(header)
        if idx < 0:
            # keep a possible header prefix at the end
            keep = len(header) - 1
            del buf[:max(0, len(buf) - keep)]
            while buf and buf[0] != 0xFF:
                del buf[0]
            return None
        if idx > 0:
            del buf[:idx]
        if self.protocol == 1:
            return self._next_p1(now)
        return self._next_p2(now)

    def _next_p1(self, now: float) -> Packet | None:
        buf = self._buf
        if len(buf) < 4:
            return None
        sid, length = buf[2], buf[3]
        if sid == 0xFF or length < 2:
            del buf[0]
            return self._next(now)
        total = length + 4
        if len(buf) < total:
            return None
        raw = bytes(buf[:total])
        del buf[:total]
        self._pending_since = None
        valid = p1_checksum(raw[2:-1]) == raw[-1]
        return Packet(now, raw, sid, raw[4], raw[5:-1], valid)

    def _next_p2(self, now: float) -> Packet | None:
        buf = self._buf
        if len(buf) < 7:
            return None
        sid = buf[4]
        length = buf[5] | (buf[6] << 8)
        if sid == 0xFF or length < 3:
            del buf[0]
            return self._next(now)
        total = 7 + length
        if len(buf) < total:
            return None
        raw = bytes(buf[:total])
        del buf[:total]
        self._pending_since = None
        valid = crc16(raw[:-2]) == (raw[-2] | (raw[-1] << 8))
        region = unstuff(raw[7:-2])
        return Packet(now, raw, sid, region[0], region[1:], valid)
