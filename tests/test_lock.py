"""requirements-dev.lock: every pin has hashes and satisfies pyproject.toml's ranges."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
_PIN = re.compile(r"^([A-Za-z0-9_.-]+)==([^\s\\]+)")


def _pins() -> dict[str, tuple[str, int]]:
    """Name -> (version, number of hashes) for each requirement of the lock."""
    pins: dict[str, tuple[str, int]] = {}
    name = ""
    for line in (ROOT / "requirements-dev.lock").read_text().splitlines():
        m = _PIN.match(line)
        if m:
            name = canonicalize_name(m[1])
            pins[name] = (m[2], 0)
        elif line.strip().startswith("--hash=sha256:") and name:
            version, n = pins[name]
            pins[name] = (version, n + 1)
    return pins


def test_lock_pins_every_range_of_pyproject_with_hashes() -> None:
    """Each dependency, dev extra and build requirement is pinned inside its range, with hashes."""
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    wanted = [
        *meta["project"]["dependencies"],
        *meta["project"]["optional-dependencies"]["dev"],
        *meta["build-system"]["requires"],
    ]
    pins = _pins()
    assert all(n > 0 for _, n in pins.values())
    for spec in map(Requirement, wanted):
        version, _ = pins[canonicalize_name(spec.name)]
        assert spec.specifier.contains(version, prereleases=True), (spec, version)
    assert "pip" in pins
    # torch is the CPU build on this machine's disk, exactly: any other pin would download a
    # CUDA build of several GB.
    assert pins["torch"] == ("2.13.0+cpu", 1)
