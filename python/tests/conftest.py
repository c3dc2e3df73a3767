"""Shared fixtures: the repository's scenarios and its `dmpc` command (built by
`make bins`, which `make test` runs first), to check that the package and the command
agree."""

import json
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "deploy" / "scenarios"


def scenario(name: str) -> Path:
    path = SCENARIOS / f"{name}.toml"
    assert path.is_file(), path
    return path


def dmpc_binary() -> Path:
    """The dmpc command: $DMPC_BIN, else target/release/dmpc of this checkout."""
    path = Path(os.environ.get("DMPC_BIN", ROOT / "target" / "release" / "dmpc"))
    if not path.is_file():
        pytest.fail(f"{path}: the dmpc command is not built (run `make bins`)")
    return path


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(dmpc_binary()), *args], capture_output=True, text=True, timeout=600
    )


def cli_json(*args: str) -> dict:
    done = cli(*args, "--json")
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def cli_error(*args: str) -> str:
    """The message `dmpc` prints for a failing command (after `error: `)."""
    done = cli(*args)
    assert done.returncode != 0, done.stdout
    at = done.stderr.rfind("error: ")
    assert at >= 0, done.stderr
    return done.stderr[at + len("error: ") :].rstrip("\n")
