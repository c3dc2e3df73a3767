"""``run``: a team as separate processes, through the ``dmpc run`` launcher.

The launcher, the plant, the coordinator and one agent per subsystem are the project's
binaries (``make bins`` builds them in ``target/release``); this module only starts
the launcher and reads the run folder's ``summary.json``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any, Optional, Sequence, Union

from ._dmpc import DmpcError, Scenario

PathLike = Union[str, "os.PathLike[str]"]


def _launcher(dmpc: Optional[PathLike]) -> str:
    """The ``dmpc`` executable: the argument, ``$DMPC_BIN``, or ``dmpc`` on PATH."""
    for candidate in (dmpc, os.environ.get("DMPC_BIN")):
        if candidate:
            path = Path(candidate)
            if not (path.is_file() and os.access(path, os.X_OK)):
                raise DmpcError(f"{path}: not an executable dmpc launcher")
            return str(path)
    found = shutil.which("dmpc")
    if found is None:
        raise DmpcError(
            "run(): the dmpc launcher was not found: pass dmpc=PATH, set DMPC_BIN, "
            "or put target/release (built by `make bins`) on PATH"
        )
    return found


def run(
    scenario: Union[Scenario, PathLike],
    *,
    out: Optional[PathLike] = None,
    vehicles: Optional[int] = None,
    steps: Optional[int] = None,
    seed: Optional[int] = None,
    clock: Optional[str] = None,
    deadline_ms: Optional[float] = None,
    time_scale: Optional[float] = None,
    solver: Optional[str] = None,
    extra_args: Sequence[str] = (),
    dmpc: Optional[PathLike] = None,
    timeout: Optional[float] = None,
) -> dict[str, Any]:
    """Runs a team scenario as processes (plant, coordinator, one agent per subsystem,
    over iceoryx2) with ``dmpc run`` and returns the run's ``summary.json`` as a dict,
    with ``run_dir`` added.

    ``out`` is the run folder (default: a new temporary folder). The keyword arguments
    are ``dmpc run``'s flags (``clock`` is ``"lockstep"`` or ``"realtime"``);
    ``extra_args`` are passed as they are. A failed run raises ``DmpcError`` with the
    launcher's message.
    """
    if isinstance(scenario, Scenario):
        if not Path(scenario.path).is_file():
            raise DmpcError(
                f"{scenario.path}: run() starts processes that read the scenario file; "
                "this scenario came from text (write it to a file first)"
            )
        path = str(scenario.path)
    else:
        path = str(scenario)
    run_dir = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="dmpc-run-"))
    args = [_launcher(dmpc), "run", path, "--out", str(run_dir)]
    flags = {
        "--vehicles": vehicles,
        "--steps": steps,
        "--seed": seed,
        "--clock": clock,
        "--deadline-ms": deadline_ms,
        "--time-scale": time_scale,
        "--solver": solver,
    }
    for flag, value in flags.items():
        if value is not None:
            args += [flag, str(value)]
    args += list(extra_args)
    done = subprocess.run(args, capture_output=True, text=True, timeout=timeout)
    summary = run_dir / "summary.json"
    if done.returncode != 0:
        at = done.stderr.rfind("error: ")
        if at >= 0:
            raise DmpcError(done.stderr[at + len("error: ") :].rstrip("\n"))
        raise DmpcError(f"dmpc run exited with {done.returncode}: {done.stderr.strip()}")
    if not summary.is_file():
        raise DmpcError(f"{summary}: the run wrote no summary")
    result = json.loads(summary.read_text())
    result["run_dir"] = str(run_dir)
    return result
