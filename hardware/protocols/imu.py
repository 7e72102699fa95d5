"""The IMU behind one interface: a MicroStrain 3DM-GX5 (MIP over serial) and a simulated one.

`ImuDriver.poll()` returns the newest sample received since the last call, or None.
Drivers hold their byte buffers and queues (resources, like a CAN bus), never the
controller's state; RobotHardware keeps the last sample and its time in its Context.

MIP framing (the 3DM-GX5 data communications protocol): 0x75 0x65, descriptor set,
payload length, payload of fields [field length, field descriptor, data...], and a
two-byte Fletcher checksum over everything before it. Fields used here, big-endian
float32: set 0x80 field 0x04 scaled accelerometer (g), 0x05 scaled gyro (rad/s),
0x0A orientation quaternion (w, x, y, z); set 0x82 field 0x03 filter quaternion (+ u16 valid).
"""

from __future__ import annotations

import struct
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass
from typing import Protocol

import numpy as np

SYNC = b"\x75\x65"
G = 9.80665
SENSOR_SET = 0x80
FILTER_SET = 0x82


@dataclass(frozen=True)
class ImuSample:
    orientation: np.ndarray  # (4,) quaternion w, x, y, z of the IMU in the world
    angular_velocity: np.ndarray  # (3,) rad/s, IMU frame
    linear_acceleration: np.ndarray  # (3,) m/s^2, specific force, IMU frame


class ImuDriver(ABC):
    @abstractmethod
    def poll(self) -> ImuSample | None:
        """Newest complete sample since the last call (None if nothing new)."""

    def close(self) -> None:  # noqa: B027 (optional hook)
        pass

    @property
    def rejected(self) -> int:
        """Packets thrown away (bad checksum, garbage)."""
        return 0


class ByteStream(Protocol):
    def read(self, size: int) -> bytes: ...


def fletcher(data: bytes) -> bytes:
    s1 = s2 = 0
    for b in data:
        s1 = (s1 + b) & 0xFF
        s2 = (s2 + s1) & 0xFF
    return bytes([s1, s2])


def mip_packet(descriptor_set: int, fields: list[tuple[int, bytes]]) -> bytes:
    payload = b"".join(bytes([len(d) + 2, desc]) + d for desc, d in fields)
    if len(payload) > 255:
        raise ValueError("MIP payload longer than 255 bytes")
    body = SYNC + bytes([descriptor_set, len(payload)]) + payload
    return body + fletcher(body)


def sample_packet(s: ImuSample) -> bytes:
    """The 0x80 data packet a 3DM-GX5 streams for one sample (for tests and the simulator)."""
    return mip_packet(SENSOR_SET, [
        (0x04, struct.pack(">3f", *(np.asarray(s.linear_acceleration) / G))),
        (0x05, struct.pack(">3f", *s.angular_velocity)),
        (0x0A, struct.pack(">4f", *s.orientation)),
    ])


class MipParser:
    """Incremental MIP packet parser: feed bytes, take complete (descriptor set, fields)."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.rejected = 0

    def feed(self, data: bytes) -> list[tuple[int, dict[int, bytes]]]:
        self._buf.extend(data)
        out = []
        while True:
            start = self._buf.find(SYNC)
            if start < 0:
                if len(self._buf) > 1:  # keep a trailing 0x75 that may start a packet
                    keep = self._buf[-1:] if self._buf[-1] == SYNC[0] else b""
                    self.rejected += 1 if len(self._buf) > 8 else 0
                    self._buf = bytearray(keep)
                return out
            if start:
                del self._buf[:start]
            if len(self._buf) < 4:
                return out
            n = 4 + self._buf[3] + 2
            if len(self._buf) < n:
                return out
            packet = bytes(self._buf[:n])
            if fletcher(packet[:-2]) != packet[-2:]:
                self.rejected += 1
                del self._buf[:2]  # resynchronise on the next sync pair
                continue
            del self._buf[:n]
            fields = _split_fields(packet[4:-2])
            if fields is None:
                self.rejected += 1
                continue
            out.append((packet[2], fields))


def _split_fields(payload: bytes) -> dict[int, bytes] | None:
    fields, i = {}, 0
    while i < len(payload):
        n = payload[i]
        if n < 2 or i + n > len(payload):
            return None
        fields[payload[i + 1]] = payload[i + 2:i + n]
        i += n
    return fields


class MicrostrainMipImu(ImuDriver):
    """3DM-GX5 streaming MIP on a serial port (or any object with `read(n)`, non-blocking)."""

    def __init__(self, stream: ByteStream, chunk: int = 4096):
        self._stream, self._chunk = stream, chunk
        self._parser = MipParser()
        self._quat = np.array([1.0, 0.0, 0.0, 0.0])
        self._gyro: np.ndarray | None = None
        self._accel: np.ndarray | None = None

    @classmethod
    def open(cls, port: str, baudrate: int) -> MicrostrainMipImu:
        import serial  # pyserial: only needed on the robot

        return cls(serial.Serial(port, baudrate, timeout=0))

    @property
    def rejected(self) -> int:
        return self._parser.rejected

    def poll(self) -> ImuSample | None:
        newest = None
        for dset, fields in self._parser.feed(self._stream.read(self._chunk) or b""):
            try:
                newest = self._apply(dset, fields) or newest
            except struct.error:
                self._parser.rejected += 1
        return newest

    def _apply(self, dset: int, fields: dict[int, bytes]) -> ImuSample | None:
        if dset == FILTER_SET and 0x03 in fields:
            self._quat = np.array(struct.unpack(">4f", fields[0x03][:16]))
            return None
        if dset != SENSOR_SET:
            return None
        if 0x0A in fields:
            self._quat = np.array(struct.unpack(">4f", fields[0x0A]))
        if 0x04 in fields:
            self._accel = np.array(struct.unpack(">3f", fields[0x04])) * G
        if 0x05 in fields:
            self._gyro = np.array(struct.unpack(">3f", fields[0x05]))
        if self._gyro is None or self._accel is None:
            return None
        return ImuSample(self._quat.copy(), self._gyro.copy(), self._accel.copy())

    def close(self) -> None:
        close = getattr(self._stream, "close", None)
        if close is not None:
            close()


class SimulatedImu(ImuDriver):
    """Samples pushed by the simulated robot (`VirtualRobot`), like bytes arriving on a port."""

    def __init__(self, maxlen: int = 64):
        self._queue: deque[ImuSample] = deque(maxlen=maxlen)

    def push(self, sample: ImuSample) -> None:
        self._queue.append(sample)

    def poll(self) -> ImuSample | None:
        if not self._queue:
            return None
        newest = self._queue[-1]
        self._queue.clear()
        return newest


def mounting_rotation(rpy: list[float]) -> np.ndarray | None:
    """R_BI of the IMU's mounting (roll, pitch, yaw of its axes in the body frame B); None
    for the identity, so an unrotated IMU's samples pass untouched."""
    if not any(rpy):
        return None
    from pydrake.math import RollPitchYaw

    return RollPitchYaw(rpy).ToRotationMatrix().matrix()


def _rotated(s: ImuSample, R_new_old: np.ndarray) -> ImuSample:
    """The same motion seen in a frame whose axes are R_new_old^T of the old one's."""
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RotationMatrix

    q = np.asarray(s.orientation, dtype=float)
    R_W_old = RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix()
    q_new = RotationMatrix(R_W_old @ R_new_old.T).ToQuaternion().wxyz()
    return ImuSample(q_new, R_new_old @ s.angular_velocity, R_new_old @ s.linear_acceleration)


def imu_to_body(s: ImuSample, R_BI: np.ndarray) -> ImuSample:
    return _rotated(s, R_BI)


def body_to_imu(s: ImuSample, R_BI: np.ndarray) -> ImuSample:
    """What an IMU mounted with R_BI reports for the body's motion `s` (the simulated robot)."""
    return _rotated(s, R_BI.T)


class MountedImu(ImuDriver):
    """An IMU mounted rotated in the body: its samples turned into the body frame B."""

    def __init__(self, inner: ImuDriver, R_BI: np.ndarray):
        self._inner, self._R_BI = inner, R_BI

    def poll(self) -> ImuSample | None:
        s = self._inner.poll()
        return None if s is None else imu_to_body(s, self._R_BI)

    @property
    def rejected(self) -> int:
        return self._inner.rejected

    def close(self) -> None:
        self._inner.close()


def make_imu(cfg, simulated: SimulatedImu | None = None) -> ImuDriver:
    """The configured driver (`cfg`: config.ImuConfig), its samples in the body frame. On the
    virtual bus the simulated robot passes its IMU, which replaces whatever the config names."""
    if simulated is not None:
        driver: ImuDriver = simulated
    elif cfg.driver == "simulated":
        from hybrid_drake.config.typed_yaml import ConfigError

        raise ConfigError(None, "imu.driver", "'simulated' needs --bus virtual; on the robot: microstrain_mip")
    else:
        driver = MicrostrainMipImu.open(cfg.port, cfg.baudrate)
    R_BI = mounting_rotation(cfg.mounting_rpy)
    return driver if R_BI is None else MountedImu(driver, R_BI)
