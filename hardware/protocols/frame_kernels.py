"""Compiled per-frame work of the 500 Hz path and of the emulated drives (issue 15): CAN frames
packed and unpacked a batch at a time, as numba kernels (hybrid_drake/model/jit.py).

Mini Cheetah frames (mini_cheetah_motor.py is the reference, and the tests check every kernel
against it bit for bit): linear scaling onto 16/12-bit fields, truncated like the firmware's cast.
`ranges` rows are (p_min, p_max, v_min, v_max, kp_min, kp_max, kd_min, kd_max, t_min, t_max).

ODrive frames: `le_pack` / `le_unpack` apply a signal table built once from the DBC through
cantools' API (`odrive.SignalTable`): rows (start bit, length, signed, float, scale, offset) of
little-endian (Intel) signals, the only byte order CANSimple uses. The tests check them against
cantools' own encode/decode.

Frame bytes are uint8 arrays (n, 8); everything else float64, one dtype per argument, so one
compiled signature serves every call.
"""

from __future__ import annotations

import numpy as np

from hybrid_drake.model.jit import kernel, warm_up


@kernel
def _to_uint(x: float, lo: float, hi: float, bits: int) -> int:
    """float_to_uint of the firmware (math_ops.c), x within [lo, hi]: truncation toward zero."""
    return int((x - lo) * ((1 << bits) - 1) / (hi - lo))


@kernel
def _to_float(u: int, lo: float, hi: float, bits: int) -> float:
    return u * (hi - lo) / ((1 << bits) - 1) + lo


@kernel
def _clamp(x: float, lo: float, hi: float) -> tuple[float, int]:
    if x < lo:
        return lo, 1
    if x > hi:
        return hi, 1
    return x, 0


@kernel
def mc_pack_commands(fields: np.ndarray, ranges: np.ndarray, out: np.ndarray) -> int:
    """Command frames (n, 8) from `fields` (n, 5: p, v, kp, kd, t_ff, motor units) as
    mini_cheetah_motor.pack_command does, one row per motor; returns the clamped fields, or -1
    (nothing valid written) if any field is not finite."""
    n = fields.shape[0]
    for i in range(n):
        for k in range(5):
            if not np.isfinite(fields[i, k]):
                return -1
    clamped = 0
    for i in range(n):
        r = ranges[i]
        p, c0 = _clamp(fields[i, 0], r[0], r[1])
        v, c1 = _clamp(fields[i, 1], r[2], r[3])
        kp, c2 = _clamp(fields[i, 2], r[4], r[5])
        kd, c3 = _clamp(fields[i, 3], r[6], r[7])
        t, c4 = _clamp(fields[i, 4], r[8], r[9])
        clamped += c0 + c1 + c2 + c3 + c4
        pi = _to_uint(p, r[0], r[1], 16)
        vi = _to_uint(v, r[2], r[3], 12)
        kpi = _to_uint(kp, r[4], r[5], 12)
        kdi = _to_uint(kd, r[6], r[7], 12)
        ti = _to_uint(t, r[8], r[9], 12)
        # Every field at its maximum would read as a mode-change frame (0xFFC..0xFFE in the last
        # 12 bits after seven 0xFF): the torque is backed off below them.
        if pi == 0xFFFF and vi == 0xFFF and kpi == 0xFFF and kdi == 0xFFF and 0xFFC <= ti <= 0xFFE:
            ti = 0xFFB
            clamped += 1
        o = out[i]
        o[0], o[1] = pi >> 8, pi & 0xFF
        o[2], o[3], o[4] = vi >> 4, ((vi & 0xF) << 4) | (kpi >> 8), kpi & 0xFF
        o[5], o[6], o[7] = kdi >> 4, ((kdi & 0xF) << 4) | (ti >> 8), ti & 0xFF
    return clamped


@kernel
def mc_unpack_commands(data: np.ndarray, ranges: np.ndarray, out: np.ndarray) -> None:
    """Command frames (n, 8) -> (n, 5: p, v, kp, kd, t_ff), as unpack_command (specials not checked)."""
    for i in range(data.shape[0]):
        d, r = data[i], ranges[i]
        pi = (int(d[0]) << 8) | int(d[1])
        vi = (int(d[2]) << 4) | (int(d[3]) >> 4)
        kpi = ((int(d[3]) & 0xF) << 8) | int(d[4])
        kdi = (int(d[5]) << 4) | (int(d[6]) >> 4)
        ti = ((int(d[6]) & 0xF) << 8) | int(d[7])
        out[i, 0] = _to_float(pi, r[0], r[1], 16)
        out[i, 1] = _to_float(vi, r[2], r[3], 12)
        out[i, 2] = _to_float(kpi, r[4], r[5], 12)
        out[i, 3] = _to_float(kdi, r[6], r[7], 12)
        out[i, 4] = _to_float(ti, r[8], r[9], 12)


@kernel
def mc_pack_replies(ids: np.ndarray, fields: np.ndarray, ranges: np.ndarray, out: np.ndarray) -> int:
    """Reply frames (n, 6) from motor ids (n) and `fields` (n, 3: p, v, t), as pack_reply; returns
    the clamped fields, or -1 if any field is not finite."""
    n = fields.shape[0]
    for i in range(n):
        for k in range(3):
            if not np.isfinite(fields[i, k]):
                return -1
    clamped = 0
    for i in range(n):
        r = ranges[i]
        p, c0 = _clamp(fields[i, 0], r[0], r[1])
        v, c1 = _clamp(fields[i, 1], r[2], r[3])
        t, c2 = _clamp(fields[i, 2], r[8], r[9])
        clamped += c0 + c1 + c2
        pi = _to_uint(p, r[0], r[1], 16)
        vi = _to_uint(v, r[2], r[3], 12)
        ti = _to_uint(t, r[8], r[9], 12)
        o = out[i]
        o[0] = int(ids[i]) & 0xFF
        o[1], o[2] = pi >> 8, pi & 0xFF
        o[3], o[4], o[5] = vi >> 4, ((vi & 0xF) << 4) | (ti >> 8), ti & 0xFF
    return clamped


@kernel
def mc_unpack_replies(data: np.ndarray, ranges: np.ndarray, out: np.ndarray) -> None:
    """Reply frames (n, 6) -> (n, 3: p, v, t), as unpack_reply (the id byte is the caller's)."""
    for i in range(data.shape[0]):
        d, r = data[i], ranges[i]
        pi = (int(d[1]) << 8) | int(d[2])
        vi = (int(d[3]) << 4) | (int(d[4]) >> 4)
        ti = ((int(d[4]) & 0xF) << 8) | int(d[5])
        out[i, 0] = _to_float(pi, r[0], r[1], 16)
        out[i, 1] = _to_float(vi, r[2], r[3], 12)
        out[i, 2] = _to_float(ti, r[8], r[9], 12)


@kernel
def le_pack(table: np.ndarray, values: np.ndarray, out: np.ndarray) -> bool:
    """One message's bytes `out` (its length) from its signals' `values` (table order), little-
    endian signals: raw = (value - offset) / scale, rounded for integer signals, float32 bits for
    32-bit floats. False (out untouched) if a value is not finite."""
    word = np.uint64(0)
    f32 = np.zeros(1, np.float32)
    for k in range(table.shape[0]):
        if not np.isfinite(values[k]):
            return False
    for k in range(table.shape[0]):
        start, length = int(table[k, 0]), int(table[k, 1])
        x = (values[k] - table[k, 5]) / table[k, 4]
        if table[k, 3] > 0.5:  # float (32 bits in CANSimple)
            f32[0] = x
            raw = np.uint64(f32.view(np.uint32)[0])
        else:
            raw = np.uint64(np.int64(np.round(x)) & ((np.int64(1) << length) - 1))
        word |= raw << np.uint64(start)
    for b in range(out.shape[0]):
        out[b] = (word >> np.uint64(8 * b)) & np.uint64(0xFF)
    return True


@kernel
def le_pack_rows(table: np.ndarray, values: np.ndarray, out: np.ndarray) -> bool:
    """le_pack of each row of `values` (n, signals) into the row of `out` (n, length); False if a
    row was not finite (that row untouched)."""
    ok = True
    for r in range(values.shape[0]):
        ok = le_pack(table, values[r], out[r]) and ok
    return ok


@kernel
def le_unpack(table: np.ndarray, data: np.ndarray, out: np.ndarray) -> bool:
    """Signal values (table order) of one message's bytes, scaled; False if a float is not finite."""
    word = np.uint64(0)
    for b in range(data.shape[0]):
        word |= np.uint64(data[b]) << np.uint64(8 * b)
    u32 = np.zeros(1, np.uint32)
    ok = True
    for k in range(table.shape[0]):
        start, length = int(table[k, 0]), int(table[k, 1])
        raw = (word >> np.uint64(start)) & ((np.uint64(1) << np.uint64(length)) - np.uint64(1))
        if table[k, 3] > 0.5:
            u32[0] = np.uint32(raw)
            x = float(u32.view(np.float32)[0])
            ok = ok and np.isfinite(x)
        elif table[k, 2] > 0.5 and (raw >> np.uint64(length - 1)) & np.uint64(1):
            x = float(np.int64(raw) - (np.int64(1) << length))
        else:
            x = float(raw)
        out[k] = x * table[k, 4] + table[k, 5]
    return ok


def warm() -> None:
    """Compile (or load) every kernel here once, outside any tick: frames read from the bus are
    read-only views of their bytes (np.frombuffer), another signature to numba, so the unpacking
    kernels are warmed with both."""
    r = np.tile(np.array([-12.5, 12.5, -65.0, 65.0, 0.0, 500.0, 0.0, 5.0, -18.0, 18.0]), (2, 1))
    f5, f3 = np.zeros((2, 5)), np.zeros((2, 3))
    b8, b6 = np.zeros((2, 8), np.uint8), np.zeros((2, 6), np.uint8)
    table = np.array([[0.0, 32.0, 1.0, 1.0, 1.0, 0.0], [32.0, 32.0, 0.0, 0.0, 1.0, 0.0]])
    warm_up((mc_pack_commands, (f5, r, b8)), (mc_unpack_commands, (b8, r, f5)),
            (mc_pack_replies, (np.zeros(2), f3, r, b6)), (mc_unpack_replies, (b6, r, f3)),
            (le_pack, (table, np.zeros(2), np.zeros(8, np.uint8))), (le_pack_rows, (table, np.zeros((2, 2)), b8)),
            (le_unpack, (table, np.zeros(8, np.uint8), np.zeros(2))),
            (mc_unpack_commands, (np.frombuffer(bytes(16), np.uint8).reshape(2, 8), r, f5)),
            (mc_unpack_replies, (np.frombuffer(bytes(12), np.uint8).reshape(2, 6), r, f3)),
            (le_unpack, (table, np.frombuffer(bytes(8), np.uint8), np.zeros(2))))
