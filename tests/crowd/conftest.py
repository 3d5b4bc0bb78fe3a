"""Fixtures of the crowd tests: the Khronos glTF-Validator (node + the npm package)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


def validator_dir() -> Path | None:
    """The folder whose ``node_modules`` holds ``gltf-validator`` (``$GLTF_VALIDATOR_DIR``)."""
    cand = os.environ.get("GLTF_VALIDATOR_DIR")
    if cand and (Path(cand) / "node_modules" / "gltf-validator" / "package.json").is_file():
        return Path(cand)
    return None


@pytest.fixture(scope="session")
def gltf_validator():
    """Function ``path -> issues`` (the validator report's ``issues``: ``numErrors``,
    ``numWarnings``, ``messages``); skips where node or the validator is missing."""
    node = shutil.which("node")
    vdir = validator_dir()
    if node is None:
        pytest.skip("node is not installed, so the Khronos glTF-Validator cannot run")
    if vdir is None:
        pytest.skip("gltf-validator not installed: `npm install --prefix DIR "
                    "gltf-validator@2.0.0-dev.3.10` and set GLTF_VALIDATOR_DIR=DIR (.ci/run does)")

    def validate(path: Path) -> dict:
        proc = subprocess.run([node, str(HERE / "validate_gltf.mjs"), str(path)], cwd=vdir,
                              capture_output=True, text=True, timeout=120, check=False)
        assert proc.stdout, proc.stderr
        return json.loads(proc.stdout)["issues"]

    return validate
