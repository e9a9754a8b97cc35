"""Shared fixtures of the Python package's tests."""

import os
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "examples").glob("*.cell"))


def cellc_binary() -> pathlib.Path:
    """The `cellc` binary the package's answers are compared with: $CELLC_BIN, or the
    workspace's debug or release build."""
    env = os.environ.get("CELLC_BIN")
    candidates = [pathlib.Path(env)] if env else [ROOT / "target" / d / "cellc" for d in ("debug", "release")]
    for c in candidates:
        if c.is_file():
            return c
    raise RuntimeError(
        "no cellc binary to compare with: build it (cargo build -p cellc-cli) or set CELLC_BIN"
    )


@pytest.fixture(scope="session")
def cellc_bin() -> pathlib.Path:
    return cellc_binary()


@pytest.fixture(scope="session")
def ray_local():
    """A local Ray cluster of two CPUs for the whole session."""
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    yield ray
    ray.shutdown()
