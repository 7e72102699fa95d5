"""The IMU's mounting rotation (hardware config `imu.mounting_rpy`) is the driver's business."""

from __future__ import annotations

import dataclasses
import math
import unittest

import numpy as np
import test_hardware_virtual as hv

from hybrid_drake.hardware.protocols.imu import (
    ImuSample,
    MountedImu,
    SimulatedImu,
    body_to_imu,
    imu_to_body,
    make_imu,
    mounting_rotation,
)

MOUNT = [math.pi, 0.0, math.pi / 2]  # upside down and turned a quarter


def same_attitude(q1: np.ndarray, q2: np.ndarray) -> float:
    """Angle between two orientations (q and -q are the same)."""
    return 2.0 * math.acos(min(1.0, abs(float(np.dot(q1, q2)))))


class ImuMountingTest(unittest.TestCase):
    def test_round_trip_and_identity(self):
        self.assertIsNone(mounting_rotation([0.0, 0.0, 0.0]))
        R_BI = mounting_rotation(MOUNT)
        q = np.array([0.9, 0.1, -0.2, 0.3])
        s = ImuSample(q / np.linalg.norm(q), np.array([0.1, -0.2, 0.3]), np.array([0.0, 0.5, 9.8]))
        seen = body_to_imu(s, R_BI)
        self.assertGreater(np.linalg.norm(seen.angular_velocity - s.angular_velocity), 0.1)  # really rotated
        back = imu_to_body(seen, R_BI)
        self.assertLess(same_attitude(back.orientation, s.orientation), 1e-6)
        np.testing.assert_allclose(back.angular_velocity, s.angular_velocity, atol=1e-12)
        np.testing.assert_allclose(back.linear_acceleration, s.linear_acceleration, atol=1e-12)

    def test_rotated_imu_gives_the_same_attitude(self):
        def run(cfg):
            seen = {}

            def look(r, _):
                hw = r.station.hardware
                ctx = hw.GetMyContextFromRoot(r.context)
                seen["q"] = hw.GetOutputPort("imu_orientation").Eval(ctx).copy()
                seen["acc"] = hw.GetOutputPort("imu_linear_acceleration").Eval(ctx).copy()

            vr = hv.VirtualRun(0.8, actions={0.7: look}, cfg=cfg)
            self.assertEqual(vr.summary["faults"], [])
            return vr, seen

        plain, a = run(hv.CFG)
        cfg = dataclasses.replace(hv.CFG, imu=dataclasses.replace(hv.CFG.imu, mounting_rpy=MOUNT))
        self.assertIsInstance(make_imu(cfg.imu, SimulatedImu()), MountedImu)  # the run below is rotated
        mounted, b = run(cfg)
        self.assertLess(same_attitude(a["q"], b["q"]), 1e-4)
        np.testing.assert_allclose(a["acc"], b["acc"], atol=1e-4)
        self.assertGreater(a["acc"][2], 5.0)  # specific force up in the body frame (upside down: -g)
        np.testing.assert_allclose(plain.samples[0.7], mounted.samples[0.7], atol=1e-3)


if __name__ == "__main__":
    unittest.main()
