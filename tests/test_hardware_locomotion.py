"""The driving-stepping controller on RobotHardware (lock-step virtual bus: deterministic, unpaced)."""

from __future__ import annotations

import dataclasses
import unittest

import numpy as np
import test_hardware_virtual as hv

from hybrid_drake.config.controller_config import load_controller_config
from hybrid_drake.config.estimator_config import EstimatorChoice
from hybrid_drake.config.scenario import CommandEntry
from hybrid_drake.hardware.loading import bundled_config_path, load_hardware_config, with_timeline
from hybrid_drake.hardware.protocols import mini_cheetah_motor as mc

CFG = load_hardware_config(bundled_config_path())
LOCO = dataclasses.replace(CFG, locomotion=True, mpc_execution="sync", estimator=EstimatorChoice(shadow=False))


class LocomotionOnHardwareTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.vrun = hv.VirtualRun(3.5, commands=[CommandEntry(t=0.0, behavior="drive_step", gait="stand"),
                                               CommandEntry(t=1.5, gait="trot"),
                                               CommandEntry(t=2.5, drive_velocity=[1.0, 0.0])], cfg=LOCO)

    def test_trots_and_drives_without_a_fault(self):
        s = self.vrun.summary
        self.assertEqual((s["faults"], s["stop"]["kind"]), ([], "end"))
        z = [p[2] for t, p in self.vrun.samples.items() if t >= 1.2]
        self.assertGreater(min(z), 0.27)  # standing and trotting near p_def = 0.32 m: not fallen
        self.assertGreater(self.vrun.samples[3.5][0] - self.vrun.samples[2.5][0], 0.5)  # driving

    def test_frames_carry_the_behaviours_gains(self):
        """Stand/hold's gains (controller.yaml `gains`) during the stand-up, the WBIC's low joint
        gains (locomotion_gains) once the locomotion controller has the robot."""
        ctrl = load_controller_config(hv.ROBOT.name)
        seen = {"hold": set(), "locomotion": set()}
        for t, i, kind, values in self.vrun.host_frames():
            j = CFG.joints[i]
            # Not the first tick (damping) nor the shutdown's (t = inf: after the loop).
            if kind != "command" or j.driver != "mini_cheetah" or not (0.05 < t < 0.9 or 2.0 < t <= 3.5):
                continue
            phase = "hold" if t < 0.9 else "locomotion"
            kp_want, kd_want = ((ctrl.gains.kp_leg, ctrl.gains.kd_leg) if phase == "hold"
                                else (ctrl.wbic.joint_kp, ctrl.wbic.joint_kd))
            lsb = mc.resolution(CFG.ranges_of(j))
            g2 = j.gear_ratio**2
            self.assertAlmostEqual(values[3], kp_want[i % 4], delta=lsb.kp * g2, msg=(t, j.joint))
            self.assertAlmostEqual(values[4], kd_want[i % 4], delta=lsb.kd * g2, msg=(t, j.joint))
            seen[phase].add(i)
        self.assertEqual(len(seen["hold"]), 12)
        self.assertEqual(len(seen["locomotion"]), 12)

    def test_every_frame_within_limits(self):
        self.assertGreater(hv.check_every_frame(self, self.vrun), 16 * 1500)

    def test_bundled_timeline_loads(self):
        cfg = with_timeline(CFG, bundled_config_path().parent / "trot_then_drive.yaml")
        self.assertTrue(cfg.locomotion)
        self.assertEqual((cfg.mpc_execution, cfg.estimator.shadow), ("process", False))
        self.assertEqual([e.gait for e in cfg.commands], ["stand", "trot", "stand"])
        self.assertTrue(np.allclose(cfg.commands[-1].drive_velocity, [1.0, 0.0]))


if __name__ == "__main__":
    unittest.main()
