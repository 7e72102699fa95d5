"""`hybrid-drake plot-model` (thesis Figure 6.6): the whole-body model of 5.4.1 over one gait cycle,
from the real planner chain run open loop, through the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path

import numpy as np


class PlotModelCommandTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls._tmp = tempfile.TemporaryDirectory()
        cls.out = Path(cls._tmp.name)
        cls.proc = subprocess.run([sys.executable, "-m", "hybrid_drake.app.cli", "plot-model", "stand",
                                   "--out", str(cls.out)], capture_output=True, text=True, timeout=120)
        path = cls.out / "model.json"
        cls.data = json.loads(path.read_text()) if path.exists() else None

    @classmethod
    def tearDownClass(cls):
        cls._tmp.cleanup()

    def setUp(self):
        self.assertEqual(self.proc.returncode, 0, self.proc.stderr)
        self.assertIsNotNone(self.data)

    def test_writes_png_and_json_for_the_four_gaits(self):
        self.assertTrue((self.out / "model.png").read_bytes().startswith(b"\x89PNG"))
        self.assertEqual(sorted(self.data["gaits"]), ["bound", "pace", "pronk", "trot"])
        n = self.data["horizon_steps"]
        for name, g in self.data["gaits"].items():
            with self.subTest(gait=name):
                self.assertAlmostEqual(g["cycle_s"], n * g["dt_s"])
                for key in ("mass_kg", "ixx_kgm2", "com_b_m", "inertia_diag_kgm2"):
                    v = np.asarray(g[key], dtype=float)
                    self.assertEqual(len(v), n)
                    self.assertTrue(np.all(np.isfinite(v)), key)
                self.assertTrue(np.all(np.asarray(g["ixx_kgm2"]) > 0.0))
                for leg in ("FR", "HR"):
                    self.assertTrue(np.all(np.isfinite(g["feet_b_m"][leg])))

    def test_pronk_mass_drops_the_four_wheels_in_contact_only(self):
        total, wheels = self.data["total_mass_kg"], sum(self.data["wheel_mass_kg"])
        g = self.data["gaits"]["pronk"]
        s, m = np.asarray(g["s_ref"]), np.asarray(g["mass_kg"])
        stance, flight = s.sum(axis=1) == 4, s.sum(axis=1) == 0
        self.assertTrue(stance.any() and flight.any())
        np.testing.assert_allclose(m[stance], total - wheels, atol=1e-9)
        np.testing.assert_allclose(m[flight], total, atol=1e-9)

    def test_trot_mass_stays_between_all_wheels_down_and_total(self):
        total, wheels = self.data["total_mass_kg"], sum(self.data["wheel_mass_kg"])
        m = np.asarray(self.data["gaits"]["trot"]["mass_kg"])
        self.assertTrue(np.all(m >= total - wheels - 1e-9))
        self.assertTrue(np.all(m <= total + 1e-9))

    def test_right_feet_swing_above_their_stance_height(self):
        h = self.data["swing_height_m"]
        for name, g in self.data["gaits"].items():
            s = np.asarray(g["s_ref"])
            for leg, i in (("FR", 0), ("HR", 2)):
                with self.subTest(gait=name, leg=leg):
                    z = np.asarray(g["feet_b_m"][leg])[:, 2]
                    stance_z = np.median(z[s[:, i] > 0.5])
                    lift = z.max() - stance_z
                    self.assertGreater(lift, 0.5 * h)
                    self.assertLess(lift, 1.5 * h)


class PlotModelBadInputTest(unittest.TestCase):
    def test_bad_override_exits_2_naming_the_key(self):
        with tempfile.TemporaryDirectory() as out:
            proc = subprocess.run([sys.executable, "-m", "hybrid_drake.app.cli", "plot-model", "stand", "--out", out,
                                   "--set", "controller.mpc.horizon_steps=999"],
                                  capture_output=True, text=True, timeout=120)
            self.assertEqual(proc.returncode, 2, proc.stderr)
            self.assertIn("controller.mpc.horizon_steps", proc.stderr)
            self.assertFalse((Path(out) / "model.json").exists())


if __name__ == "__main__":
    unittest.main()
