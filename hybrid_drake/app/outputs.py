"""A run's output folder, written atomically, and its strict JSON.

A run writes into a temporary folder beside `--out` and renames it into place when complete:
an interrupted run never leaves a complete-looking metrics.json beside a truncated log.npz,
and the files of an earlier run never sit beside new ones (the old folder is replaced whole).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
import traceback
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from hybrid_drake.config.typed_yaml import ConfigError

# What a run (or `hybrid-drake diagram`) puts in its folder; a folder holding anything else is
# not replaced, so a mistyped `--out ~` never deletes a user's files.
KNOWN_OUTPUTS = frozenset({"metrics.json", "log.npz", "plots.png", "replay.html", "error.log",
                           "diagram.svg", "diagram.dot", "model.png", "model.json"})
ERROR_LOG = "error.log"


class RunFailedError(Exception):
    """An unexpected error during a run; its traceback is in `log` (the output folder's error.log)."""

    def __init__(self, cause: BaseException, log: Path):
        self.cause, self.log = cause, log
        super().__init__(f"{type(cause).__name__}: {cause}")


def package_version() -> str | None:
    try:
        return metadata.version("hybrid-drake")
    except metadata.PackageNotFoundError:  # running from a checkout that was never installed
        return None


def check_out_dir(out: Path) -> Path:
    """The absolute output folder; a ConfigError unless it can be (re)written as a whole."""
    out = Path(os.path.abspath(out))
    if out.name in ("", ".", ".."):
        raise ConfigError(out, "--out", "must name a folder")
    if out.exists() and not out.is_dir():
        raise ConfigError(out, "--out", "is a file, not a folder")
    if out.is_dir():
        foreign = sorted(p.name for p in out.iterdir() if p.name not in KNOWN_OUTPUTS)
        if foreign:
            raise ConfigError(out, "--out", f"holds files that are not a run's outputs ({', '.join(foreign[:3])}); "
                                            "a run replaces its folder whole, so choose a new or empty one")
    existing = next(d for d in out.parents if d.exists())
    if not existing.is_dir():
        raise ConfigError(out, "--out", f"{existing} is a file, not a folder")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(out, "--out", f"cannot create its parent folder: {err.strerror or err}") from None
    if not os.access(out.parent, os.W_OK | os.X_OK):
        raise ConfigError(out, "--out", "its parent folder is not writable")
    return out


@contextlib.contextmanager
def staged_output(out: Path) -> Iterator[Path]:
    """Yields a temporary folder beside `out` to write into; on success it replaces `out`.

    On an unexpected error the folder is emptied, holds only error.log (the traceback), and
    replaces `out`; RunFailedError is raised. On bad input or an interrupt `out` is left as it was.
    """
    out = check_out_dir(out)
    try:
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    except OSError as err:
        raise ConfigError(out, "--out", f"cannot write beside it: {err.strerror or err}") from None
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(stage, 0o777 & ~umask)  # mkdtemp makes it private; outputs get the usual mode
    try:
        yield stage
    except (ConfigError, RunFailedError):
        shutil.rmtree(stage, ignore_errors=True)
        raise
    except Exception as err:
        shutil.rmtree(stage, ignore_errors=True)
        stage.mkdir()
        (stage / ERROR_LOG).write_text(traceback.format_exc())
        _replace(stage, out)
        raise RunFailedError(err, out / ERROR_LOG) from err
    except BaseException:  # KeyboardInterrupt, SystemExit
        shutil.rmtree(stage, ignore_errors=True)
        raise
    _replace(stage, out)


def _replace(stage: Path, out: Path) -> None:
    """Renames `stage` to `out`, moving an earlier `out` aside first and deleting it after."""
    old = None
    if out.exists():
        old = out.with_name(f".{out.name}.old-{stage.name.rsplit('-', 1)[-1]}")
        os.replace(out, old)
    try:
        os.replace(stage, out)
    except OSError:
        if old is not None:
            os.replace(old, out)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def json_safe(value: Any) -> Any:
    """Plain JSON data: NaN and inf become null, numpy scalars and arrays become Python ones."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, data: Any) -> None:
    """Strict JSON (no NaN tokens, which are not JSON), one trailing newline."""
    path.write_text(json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n")
