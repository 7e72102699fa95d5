"""Fuzzing the one gate for bad input: malformed scenario files made from the bundled ones.

Every generated case is meant to be rejected: in-process, load_scenario must raise a
ConfigError with a one-line bounded message (never another exception, never accept it) and
finish quickly; a sample goes through the CLI, which must exit 2 with one line on stderr.
The generator is seeded, so a failure names a case that reproduces.
"""

from __future__ import annotations

import collections
import copy
import math
import random
import subprocess
import sys
import tempfile
import time
import unittest
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from hybrid_drake.config.resources import scenarios_dir
from hybrid_drake.config.scenario import load_scenario
from hybrid_drake.config.typed_yaml import ConfigError, read_yaml

SEED = 20240611
CASE_TIME_LIMIT_S = 5.0  # a hang detector on a loaded machine, not a speed test
CLI_SAMPLE = 10
BUNDLED = sorted(scenarios_dir().glob("*.yaml"))


@dataclass
class Case:
    category: str
    label: str
    content: bytes
    overrides: list[str] = field(default_factory=list)


def _dump(data: Any) -> bytes:
    return yaml.safe_dump(data, sort_keys=False, width=10_000).encode()


def _paths(node: Any, path: tuple = ()) -> Iterator[tuple[tuple, Any]]:
    """Every (path, value) below node: mapping keys and list indices, containers included."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        yield path + (k,), v
        yield from _paths(v, path + (k,))


def _set(data: Any, path: tuple, value: Any) -> Any:
    out = copy.deepcopy(data)
    node = out
    for step in path[:-1]:
        node = node[step]
    node[path[-1]] = value
    return out


def _rename(data: Any, path: tuple) -> Any:
    """A copy of data with the key at path misspelt (suffix `_x`), order kept."""
    out = copy.deepcopy(data)
    node = out
    for step in path[:-1]:
        node = node[step]
    items = list(node.items())
    node.clear()
    node.update((k + "_x" if k == path[-1] else k, v) for k, v in items)
    return out


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _wrong_types(v: Any) -> list[Any]:
    """Values of a type the field at v cannot take (never null: optional fields accept it)."""
    if isinstance(v, bool):
        return ["maybe", 1, [True]]
    if _is_number(v):
        return ["fast", [1.0], {"a": 1.0}, True]
    if isinstance(v, str):
        return [12, [v], {"a": v}]
    if isinstance(v, list):
        return [3.0, "x", {"a": 1}]
    return [[1], "x", 5]


# Fields of the bundled scenarios for which a negative value is impossible.
_POSITIVE = {"duration", "time_step", "friction", "t", "seed", "min_distance_m", "max_tilt_deg",
             "min_obstacle_contact_s", "max_estimator_position_rmse_m", "max_distance_m"}
_RANGE_BREAKERS = [  # (override, why) - each just outside a stated range
    ("plant.time_step=0.01", "time step"), ("plant.friction=10", "friction"), ("duration=601", "duration"),
    ("seed=2147483648", "seed"), ("commands[0].yaw_rate=100", "yaw rate"),
    ("commands[0].drive_velocity=[100, 0]", "velocity"), ("commands[0].pose_offset={height: 1.0}", "height"),
    ("commands[0].pose_offset={rpy: [2.0, 0, 0]}", "rpy"), ("commands[0].jump_height=1.0", "jump"),
    ("commands[0].gait_character=2", "gait character"), ("expect.max_tilt_deg=1000", "expect tilt"),
    ("disturbances=[{start: 1, duration: 0.1, force: [1e5, 0, 0]}]", "force"),
    ("disturbances=[{start: 1e9, duration: 0.1}]", "start"),
    ("disturbances=[{start: 1, duration: 0}]", "zero duration"),
    ("terrain.obstacles=[{center: [1e6, 0, 0], size: [1, 1, 1]}]", "far obstacle"),
    ("terrain.obstacles=[{center: [1, 0, 0], size: [1000, 1, 1]}]", "huge obstacle"),
    ("controller.rates.mpc_hz=1e9", "1e9 Hz rate"), ("controller.hold.stand_up_duration=1e300", "stand-up"),
    ("controller.gains.kd_wheel=0", "kd_wheel"), ("controller.estimator.kappa=-1", "kappa"),
]
_BAD_SETS = ["=1", "a..b=1", "a[x]=1", "[0]=1", "duration", "duration=[1", "commands[]=1", "commands[-1].t=1",
             "commands[99].t=1", ".duration=1", "duration.=1", "dura tion=1", "duration=&a 1", "duration=*a",
             "duration=!!python/object/apply:os.system [ls]", "duration=!!float x", "duration=.nan",
             "duration=-.inf", "plant.friction=slippery", "name=" + "x" * 5000, "commands[0].t=.nan",
             "commands[1].t=.nan", "controller.rates.mpc_hz=.nan", "controller.hold.stand_up_duration=.nan",
             "duration={a: 1, a: 2}", "commands[0].gait=moonwalk", "seed=1.5", "name=../../etc", "robot=../x",
             "duration=" + "[" * 100 + "]" * 100]


def _alias_bomb(levels: int = 9) -> bytes:
    lines = ["name: bomb", "duration: 1.0", 'a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, levels)]
    lines.append(f"controller: *a{levels - 1}")
    return ("\n".join(lines) + "\n").encode()


def generate(seed: int = SEED) -> list[Case]:
    """The malformed corpus: a few hundred cases over the bundled scenarios, all to be rejected."""
    rng = random.Random(seed)
    cases: list[Case] = []
    for path in BUNDLED:
        data, text, stem = read_yaml(path), path.read_bytes(), path.stem
        paths = list(_paths(data))
        keyed = [(p, v) for p, v in paths if isinstance(p[-1], str)]
        numbers = [(p, v) for p, v in paths if _is_number(v)]
        for key in ("name", "duration"):
            cases.append(Case("deleted key", f"{stem}: -{key}", _dump({k: v for k, v in data.items() if k != key})))
        for p, _ in rng.sample(keyed, min(6, len(keyed))):
            cases.append(Case("renamed key", f"{stem}: {p} renamed", _dump(_rename(data, p))))
        for p, v in rng.sample(paths, min(8, len(paths))):
            wrong = rng.choice(_wrong_types(v))
            cases.append(Case("wrong type", f"{stem}: {p}={wrong!r}", _dump(_set(data, p, wrong))))
        for p, _ in rng.sample(numbers, min(6, len(numbers))):
            bad = rng.choice([math.nan, math.inf, -math.inf, 1e300, -1e300, 1e9, -1e9])
            cases.append(Case("non-finite or huge number", f"{stem}: {p}={bad}", _dump(_set(data, p, bad))))
        for p, _ in numbers:
            if p[-1] in _POSITIVE:
                cases.append(Case("negative number", f"{stem}: {p}=-1", _dump(_set(data, p, -1))))
        for override, why in rng.sample(_RANGE_BREAKERS, 5):
            cases.append(Case("out of range", f"{stem}: {why}", text, [override]))
        cases += [Case("empty", f"{stem}: {label}", body) for label, body in
                  [("empty", b""), ("blank", b"  \n\n"), ("comment", b"# nothing\n"), ("null", b"null\n"),
                   ("list", b"[]\n"), ("number", b"42\n")]][rng.randrange(2):][:3]
        cases.append(Case("binary", f"{stem}: random bytes", rng.randbytes(200) + b"\x00"))
        cases.append(Case("binary", f"{stem}: png header", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + text))
        cases.append(Case("binary", f"{stem}: utf-16", text.decode().encode("utf-16")))
        cases.append(Case("non-UTF-8", f"{stem}: latin-1 name", text.replace(stem.encode(), b"caf\xe9", 1)))
        cases.append(Case("non-UTF-8", f"{stem}: stray 0xff", text + b"\n# \xff\xfe\n"))
        cases.append(Case("alias", f"{stem}: anchor and alias",
                          text + b"\nexpect: &e {fell: false}\ncontroller: {hold: *e}\n"))
        cases.append(Case("alias", f"{stem}: anchored name", text.replace(b"name: ", b"name: &n ", 1)))
        depth = rng.choice([40, 1000, 100_000])
        cases.append(Case("deep nesting", f"{stem}: flow depth {depth}",
                          text + b"\ncontroller: " + b"[" * depth + b"]" * depth + b"\n"))
        cases.append(Case("deep nesting", f"{stem}: block depth 60",
                          text + b"\ncontroller:\n" + b"".join(b"  " * (i + 1) + b"k:\n" for i in range(60))))
        lines = _dump(data).decode().splitlines(keepends=True)
        key_lines = [i for i, ln in enumerate(lines) if ln.lstrip().split(":")[0].isidentifier() and ":" in ln]
        for i in rng.sample(key_lines, min(3, len(key_lines))):
            dup = lines[:i + 1] + [lines[i].replace("- ", "  ", 1)] + lines[i + 1:]
            cases.append(Case("duplicate key", f"{stem}: line {i + 1} twice", "".join(dup).encode()))
        commands = data.get("commands", [])
        for word in rng.sample(["moonwalk", "Trot", "trot ", "", "gallop2", "x" * 2000], 2):
            bad = _set(data, ("commands",), [*commands, {"t": 9.0, "gait": word}])
            cases.append(Case("unknown name", f"{stem}: gait {word[:12]!r}", _dump(bad)))
        for key, word in [("behavior", "fly"), ("contact_model", "soft"), ("tire_collision", "torus")]:
            where = ("commands", 0, key) if key == "behavior" else ("plant", key)
            cases.append(Case("unknown name", f"{stem}: {key}={word}",
                              _dump(_set({**data, "plant": dict(data.get("plant", {})),
                                          "commands": commands or [{"t": 0.0}]}, where, word))))
        cases.append(Case("unknown name", f"{stem}: estimator variant",
                          _dump({**data, "estimator": {"variant": "ekf"}})))
        if len(commands) >= 2:
            cases.append(Case("commands out of order", f"{stem}: reversed",
                              _dump({**data, "commands": commands[::-1]})))
        cases.append(Case("commands out of order", f"{stem}: late entry first",
                          _dump({**data, "commands": [{"t": 5.0}, *commands, {"t": 0.5}]})))
        for size in ([0.1, 0.0, 0.1], [-1.0, 1.0, 1.0], [0.1, 0.1], [0.0, 0.0, 0.0]):
            bad = {**data, "terrain": {"obstacles": [{"center": [1.0, 0.0, 0.0], "size": size}]}}
            cases.append(Case("zero-size obstacle", f"{stem}: size {size}", _dump(bad)))
        for name in ["../escape", "a/b", "", " x", ".hidden", "x" * 65, "na\tme", "ünï"]:
            cases.append(Case("bad name", f"{stem}: name {name[:10]!r}", _dump({**data, "name": name})))
        for override in rng.sample(_BAD_SETS, 6):
            cases.append(Case("bad --set", f"{stem}: --set {override[:40]}", text, [override]))
    cases.append(Case("alias", "alias bomb (9 levels)", _alias_bomb()))
    cases.append(Case("huge file", "2 MB of comments", b"name: big\nduration: 1\n" + b"#" * 2_000_000 + b"\n"))
    return cases


def _check_rejected(test: unittest.TestCase, case: Case, directory: Path) -> None:
    path = directory / "case.yaml"
    path.write_bytes(case.content)
    start = time.perf_counter()
    try:
        load_scenario(path, case.overrides)
    except ConfigError as err:
        message = str(err)
        test.assertNotIn("\n", message)
        test.assertLess(len(message), 800)
    else:
        test.fail(f"accepted: {case.category}: {case.label}")
    finally:
        test.assertLess(time.perf_counter() - start, CASE_TIME_LIMIT_S, f"slow: {case.label}")


class FuzzLoaderTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.cases = generate()

    def test_corpus_is_large_and_varied(self):
        counts = collections.Counter(c.category for c in self.cases)
        self.assertGreaterEqual(len(self.cases), 250)
        self.assertGreaterEqual(len(counts), 15)

    def test_bundled_scenarios_still_load(self):
        for path in BUNDLED:
            load_scenario(path)

    def test_every_case_is_rejected_cleanly(self):
        with tempfile.TemporaryDirectory() as d:
            for i, case in enumerate(self.cases):
                with self.subTest(i=i, category=case.category, label=case.label):
                    _check_rejected(self, case, Path(d))

    def test_cli_exits_2_with_one_line(self):
        rng = random.Random(SEED)
        by_category = collections.defaultdict(list)
        for case in self.cases:
            by_category[case.category].append(case)
        sample = [rng.choice(by_category[c]) for c in rng.sample(sorted(by_category), CLI_SAMPLE)]
        with tempfile.TemporaryDirectory() as d:
            path, out = Path(d) / "case.yaml", Path(d) / "out"
            for case in sample:
                with self.subTest(category=case.category, label=case.label):
                    path.write_bytes(case.content)
                    sets = [a for s in case.overrides for a in ("--set", s)]
                    proc = subprocess.run([sys.executable, "-m", "hybrid_drake.app.cli", "run", str(path),
                                           "--out", str(out), "--quiet", *sets],
                                          capture_output=True, text=True, timeout=120)
                    lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and not ln.startswith("INFO:")]
                    self.assertEqual(proc.returncode, 2, proc.stderr[-2000:])
                    self.assertEqual(len(lines), 1, proc.stderr[-2000:])
                    self.assertTrue(lines[0].startswith("error: "), lines[0])
                    self.assertNotIn("Traceback", proc.stderr)
                    self.assertFalse(out.exists())

    def test_set_values_are_yaml_1_2(self):
        path = BUNDLED[0]
        sc = load_scenario(path, ["plant.time_step=1e-3", "duration=2E0", "seed=012"])
        self.assertEqual((sc.plant.time_step, sc.duration, sc.seed), (0.001, 2.0, 12))


if __name__ == "__main__":
    unittest.main()
