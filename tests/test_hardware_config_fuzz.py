"""Malformed hardware configs made from the shipped one (issue 8, part 5).

Every numeric leaf of hardware/wheeled_mini_cheetah.yaml is replaced in turn by values no
field may take (NaN, +-inf, a string, a list, 1e9) and by edge values (-1, 0). The loader
must refuse the first kind with a ConfigError naming the key, and never raise anything
else (a traceback), for either kind.
"""

from __future__ import annotations

import copy
import math
import tempfile
import unittest
from pathlib import Path

import yaml

from hybrid_drake.config.typed_yaml import ConfigError
from hybrid_drake.hardware.loading import bundled_config_path, load_hardware_config

SHIPPED = yaml.safe_load(bundled_config_path().read_text())
NONSENSE = (math.nan, math.inf, -math.inf, "x", [], 1e9)
EDGES = (-1, 0)


def numeric_leaves(node, path=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from numeric_leaves(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from numeric_leaves(v, (*path, i))
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        yield path


def replaced(path, value):
    data = copy.deepcopy(SHIPPED)
    node = data
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return data


def key_name(path) -> str:
    return "".join(f"[{k}]" if isinstance(k, int) else f".{k}" for k in path).lstrip(".")


class ConfigFuzzTest(unittest.TestCase):
    def test_malformed_configs_are_refused_with_one_line_never_a_traceback(self):
        leaves = list(numeric_leaves(SHIPPED))
        self.assertGreater(len(leaves), 60)
        tried = refused = 0
        accepted_edges = []
        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "fuzz.yaml"
            for path in leaves:
                for value in NONSENSE + EDGES:
                    p.write_text(yaml.safe_dump(replaced(path, value)))
                    tried += 1
                    try:
                        load_hardware_config(p)
                    except ConfigError as err:
                        refused += 1
                        self.assertEqual(len(str(err).splitlines()), 1, str(err))
                        self.assertIn("fuzz.yaml", str(err))
                        continue
                    # Anything else raised is a traceback: the test errors out here.
                    if value in EDGES:
                        accepted_edges.append(f"{key_name(path)}={value}")
                        continue
                    self.fail(f"accepted {key_name(path)}: {value!r}")
        self.assertGreater(tried, 400)
        # The edge values that are legal settings: a direction of -1, no noise, no latency,
        # gains starting at 0, seed 0, host id 0, unpaced (tests), normal scheduling, the CPUs' idle
        # states left be (-1) or held to waking at once (0). Nothing else.
        legal = {f"joints[{i}].direction=-1" for i in range(16)} | {
            "realtime_rate=0", "host_id=0", "motor_ranges.kp[0]=0", "motor_ranges.kd[0]=0",
            "realtime.fifo_priority=0", "virtual.fifo_priority=0",
            "realtime.cpu_wakeup_latency_us=0", "realtime.cpu_wakeup_latency_us=-1"} | {
            f"virtual.{k}=0" for k in ("latency", "drop_rate", "position_noise", "velocity_noise", "torque_noise",
                                       "seed")}
        self.assertLessEqual(set(accepted_edges), legal)
        print(f"{tried} configs, {refused} refused; legal edge values accepted: {len(accepted_edges)}")

    def test_what_the_issue_found_is_refused(self):
        cases = {("safety", "motor_timeout"): math.nan, ("safety", "deadline_slack"): math.nan,
                 ("loop_rate_hz",): math.inf, ("safety", "shutdown_damping"): math.nan,
                 ("safety", "damping_kd"): -1.0, ("host_id",): -1,
                 ("joints", 2, "gear_ratio"): math.nan,
                 # issue 23: paced at 1e-12 x real time, the loop waited ~60 years for its first tick.
                 ("realtime_rate",): 1e-12, ("virtual", "plant", "time_step"): 1e-9}
        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "bad.yaml"
            for path, value in cases.items():
                p.write_text(yaml.safe_dump(replaced(path, value)))
                with self.assertRaises(ConfigError, msg=key_name(path)) as ctx:
                    load_hardware_config(p)
                self.assertIn(str(path[-1]), str(ctx.exception))
            for rate in (0.0, 0.01):  # unpaced (tests), and the slowest paced run
                p.write_text(yaml.safe_dump(replaced(("realtime_rate",), rate)))
                self.assertEqual(load_hardware_config(p).realtime_rate, rate)


if __name__ == "__main__":
    unittest.main()
