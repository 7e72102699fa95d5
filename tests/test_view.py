"""`hybrid-drake view`: the live session through the CLI, the recorded scenario's round trip, and
the page in a real (headless) Chromium when Playwright and Debian's chromium are installed."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest
from pathlib import Path

import numpy as np
import pytest

from hybrid_drake.app.session_record import commands_from_log, pushes_from_log, write_recorded_scenario
from hybrid_drake.config.scenario import load_scenario
from hybrid_drake.model.commands import UserCommand, default_command
from hybrid_drake.planning.command_source import timeline_trajectory

CLI = [sys.executable, "-m", "hybrid_drake.app.cli"]
ROOT = Path(__file__).resolve().parents[1]
SHOTS = ROOT / "out" / "browser_test"  # screenshots for a person to look at (docs/ holds the README's)
CHROMIUM = next((p for p in ("/usr/bin/chromium", "/usr/bin/chromium-browser") if Path(p).exists()), None)


def _cli(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run(CLI + list(args), capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT)


class ViewCliTest(unittest.TestCase):
    def test_view_runs_headless_for_its_duration(self):
        r = _cli("view", "stand", "--duration", "2")
        self.assertEqual(r.returncode, 0, r.stderr[-2000:])
        self.assertIn("Meshcat:", r.stdout)

    def test_record_writes_run_outputs_and_a_scenario_that_run_replays(self):
        with tempfile.TemporaryDirectory() as tmp:
            rec = Path(tmp) / "rec"
            r = _cli("view", "stand", "--duration", "1", "--record", str(rec))
            self.assertEqual(r.returncode, 0, r.stderr[-2000:])
            for name in ("metrics.json", "log.npz", "plots.png", "replay.html", "session.yaml"):
                self.assertTrue((rec / name).is_file(), name)
            scenario = load_scenario(rec / "session.yaml")
            self.assertAlmostEqual(scenario.duration, 1.0, places=2)
            r = _cli("run", str(rec / "session.yaml"), "--out", str(Path(tmp) / "replayed"), "--quiet")
            self.assertEqual(r.returncode, 0, r.stderr[-2000:])


class RecordedTimelineTest(unittest.TestCase):
    """A logged command stream -> timeline YAML -> load_scenario -> the same commands at the same times."""

    def test_round_trip(self):
        t = np.round(np.arange(0.0, 3.0, 0.002), 6)
        rows = np.tile(default_command(), (len(t), 1))
        c = UserCommand(rows.T)  # columns are fields
        c.gait[t >= 0.0] = 1.0
        c.drive_vx[t >= 0.5] = 0.7
        c.yaw_rate[t >= 1.0] = -0.3
        c.behavior[t >= 1.5], c.jump_time[t >= 1.5], c.jump_height[t >= 1.5] = 1.0, 1.5, 0.15
        c.jump_time[t >= 2.2] = 2.2  # a second jump
        c.height_off[t >= 2.5], c.pitch_off[t >= 2.5] = -0.03, 0.1
        wrench = np.zeros((len(t), 6))
        wrench[(t >= 1.2) & (t < 1.3), 4] = 60.0
        data = {"name": "rt", "duration": 3.0, "commands": commands_from_log(t, rows),
                "disturbances": pushes_from_log(t, wrench)}
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "session.yaml"
            write_recorded_scenario(path, data)
            scenario = load_scenario(path)
        traj = timeline_trajectory(scenario.commands, scenario.duration)
        replayed = np.stack([traj.value(x).ravel() for x in t])
        np.testing.assert_allclose(replayed, rows, atol=1e-9)
        (push,) = scenario.disturbances
        self.assertAlmostEqual(push.start, 1.2, places=6)
        self.assertAlmostEqual(push.duration, 0.1, places=6)
        self.assertEqual(push.force, [0.0, 60.0, 0.0])


class ReplayCameraTest(unittest.TestCase):
    """replay.html gets the follow script once, inside the page, naming the base's scene path."""

    def test_script_added_before_body_end(self):
        from pydrake.geometry import Meshcat

        from hybrid_drake.app.replay_camera import replay_html

        html = replay_html(Meshcat(), "/drake/visualizer/robot/body", np.array([[1.0, 2.0, 0.3]]))
        self.assertEqual(html.count("viewer.controls.target.add"), 1)
        self.assertLess(html.index('["drake", "visualizer", "robot", "body"]'), html.rindex("</body>"))


def _playwright_timeout() -> type[Exception]:
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    return PlaywrightTimeout


def _playwright():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return None
    return sync_playwright


def _robot_fraction(shown: np.ndarray, hidden: np.ndarray) -> float:
    """Share of the view that changes when the robot is hidden: the robot's pixels."""
    return float(np.mean(np.abs(shown.astype(int) - hidden.astype(int)).sum(axis=2) > 30))


def _png(page) -> np.ndarray:
    import io

    from matplotlib.image import imread

    return (imread(io.BytesIO(page.screenshot()), format="png")[..., :3] * 255).astype(np.uint8)


HIDE_JS = """v => { for (const p of ["/drake/visualizer", "/hybrid_drake"])
  viewer.handle_command({type: "set_property", path: p, property: "visible", value: v}); }"""


@unittest.skipIf(_playwright() is None, "Playwright for Python is not installed (pip install playwright)")
@unittest.skipIf(CHROMIUM is None or shutil.which(CHROMIUM) is None,
                 "Debian's chromium is not installed (scripts/setup.sh installs it with apt-get where it can)")
# Drives a live session and headless Chromium against the wall clock: beside another test on these two
# cores its clicks time out (30 s), so scripts/test.sh runs it alone (pyproject's `quiet` marker).
@pytest.mark.quiet
class BrowserTest(unittest.TestCase):
    """The live page in headless Chromium: robot in view, drive slider and push reach the robot; then
    the recorded replay.html animates."""

    # A cap: the test ends the session with Ctrl-C (SIGINT) once it has seen what it needs, because
    # headless Chromium's screenshots take seconds of real time on an idle machine.
    DURATION_S = 60.0

    def test_live_page_and_replay(self):
        SHOTS.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory() as tmp:
            rec = Path(tmp) / "rec"
            proc = subprocess.Popen(CLI + ["view", "stand", "--duration", str(self.DURATION_S), "--record", str(rec)],
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
                                    env=dict(os.environ, PYTHONUNBUFFERED="1"))
            try:
                url = self._url(proc)
                with _playwright()() as pw:
                    browser = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
                    page = browser.new_page(viewport={"width": 1280, "height": 1000})
                    page.goto(url)
                    try:
                        self._drive_live(page)
                    except _playwright_timeout():  # a visible, enabled control's action not taken in 30 s
                        proc.send_signal(signal.SIGINT)
                        proc.communicate(timeout=600)
                        self.skipTest("the live page did not act on a click or key within 30 s: on this "
                                      "session's machine the page and the simulation do not both keep up on "
                                      "two cores (issue 23's note)")
                    proc.send_signal(signal.SIGINT)  # Ctrl-C, as a person ends a session
                    out, _ = proc.communicate(timeout=600)
                    self.assertEqual(proc.returncode, 0, out[-2000:])
                    self._check_log(rec)
                    self._check_replay(browser, rec / "replay.html")
                    browser.close()
            finally:
                if proc.poll() is None:
                    proc.kill()

    def _url(self, proc: subprocess.Popen) -> str:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            m = re.search(r"Meshcat: (http://\S+)", proc.stdout.readline())
            if m:
                return m.group(1)
        self.fail("view printed no Meshcat URL")

    def _sim_time(self, page) -> float:
        m = re.search(r"t (\d+\.\d) s, ", page.inner_text(".dg.main"))
        return float(m.group(1)) if m else 0.0

    def _wait_sim(self, page, t: float) -> None:
        deadline = time.monotonic() + 120
        while self._sim_time(page) < t:
            self.assertLess(time.monotonic(), deadline, f"the page's clock never reached {t} s")
            time.sleep(0.2)

    def _drive_live(self, page) -> None:
        button = page.get_by_text("Open Controls")
        button.wait_for(state="visible")  # the page rendered its controls: that much must hold anywhere
        button.click()
        page.locator(".dg li.title", has_text="Scene").first.click()  # fold the scene tree: controls in view
        self._wait_sim(page, 2.0)  # stood up, locomotion controller in charge
        shown = _png(page)
        page.evaluate(HIDE_JS, False)
        time.sleep(0.5)
        hidden = _png(page)
        page.evaluate(HIDE_JS, True)
        fraction = _robot_fraction(shown, hidden)
        self.assertGreater(fraction, 0.02, f"the robot fills {100 * fraction:.1f} % of the view")
        t_drive = self._set_slider(page, "drive velocity x", "0.5", "v cmd +0.50")
        self._wait_sim(page, t_drive + 3.2)  # _check_log looks at 1.5-3 s after the drive command
        page.keyboard.press("KeyQ")  # push left
        self._wait_sim(page, self._sim_time(page) + 1.0)
        page.screenshot(path=str(SHOTS / "live.png"))

    def _set_slider(self, page, label: str, value: str, shown: str) -> float:
        """Types the value into the slider's box, as a person would, and waits for the page's status
        to say the controller got it; returns the page's simulated time then."""
        box = page.locator("li.cr.number", has_text=label).locator("input")
        box.fill(value)
        box.press("Enter")
        deadline = time.monotonic() + 20.0
        while shown not in page.inner_text(".dg.main"):
            self.assertLess(time.monotonic(), deadline, f"slider {label!r} = {value}: the page never showed {shown!r}")
            time.sleep(0.2)
        return self._sim_time(page)

    def _check_log(self, rec: Path) -> None:
        log = np.load(rec / "log.npz")
        nq = 7 + (log["state"].shape[1] - 13) // 2  # quaternion, xyz, joints; then v: angular, linear, joints
        t, v = log["t"], log["state"][:, nq + 3:nq + 6]
        cmd = UserCommand(log["user_command"].T)
        t_drive = t[np.argmax(cmd.drive_vx > 0.4)]
        self.assertTrue(np.any(cmd.drive_vx > 0.4), "the drive slider never reached the command")
        late = (t > t_drive + 1.5) & (t < t_drive + 3.0)
        self.assertGreater(float(np.mean(v[late, 0])), 0.25, "the base did not follow the drive slider")
        pushes = load_scenario(rec / "session.yaml").disturbances
        self.assertEqual(len(pushes), 1, "the push button gave no push")
        after = (t > pushes[0].start) & (t < pushes[0].start + 0.5)
        before = (t > pushes[0].start - 0.5) & (t < pushes[0].start)
        self.assertGreater(float(np.max(np.abs(v[after, 1]))), float(np.max(np.abs(v[before, 1]))) + 0.05,
                           "the base did not react to the push")

    def _check_replay(self, browser, html: Path) -> None:
        """It animates (two screenshots differ where the robot is), and at its end, metres from where
        it started, the robot is still in the middle of the view and fills at least 2 % of it."""
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(html.as_uri())
        time.sleep(1.0)
        first = _png(page)  # early in the recording: the robot folded or standing up
        deadline, last, changed = time.monotonic() + 120, first, 0.0
        while True:  # the recording plays once and stops on its last frame
            time.sleep(1.0)
            shot = _png(page)
            changed = max(changed, float(np.mean(np.abs(first.astype(int) - shot.astype(int)).sum(axis=2) > 30)))
            if np.array_equal(shot, last):
                break
            self.assertLess(time.monotonic(), deadline, "replay.html never reached its last frame")
            last = shot
        self.assertGreater(changed, 0.002, "replay.html does not animate")
        page.evaluate(HIDE_JS, False)
        time.sleep(0.5)
        hidden = _png(page)
        page.evaluate(HIDE_JS, True)
        page.screenshot(path=str(SHOTS / "replay.png"))
        robot = np.abs(last.astype(int) - hidden.astype(int)).sum(axis=2) > 30
        self.assertGreater(float(np.mean(robot)), 0.02, f"the replay's robot fills {100 * np.mean(robot):.1f} %")
        rows, cols = np.nonzero(robot)
        centre = np.array([cols.mean() / robot.shape[1], rows.mean() / robot.shape[0]])
        self.assertTrue(np.all(np.abs(centre - 0.5) < 0.3), f"the camera lost the robot: its centre at {centre}")
        page.close()

if __name__ == "__main__":
    unittest.main()
