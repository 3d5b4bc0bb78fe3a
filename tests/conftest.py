from __future__ import annotations

import pytest

from torchtexture import read_bvh
from torchtexture.data import cmu_take

CMU_TAKES = ("35_01", "35_02", "131_01", "131_02")


@pytest.fixture(scope="session")
def cmu_path():
    """Function ``name -> Path`` of a CMU take in ../shared/data (or $TORCHTEXTURE_DATA)."""
    return cmu_take


@pytest.fixture(scope="session")
def walk_35_01():
    return read_bvh(cmu_take("35_01"))


@pytest.fixture(scope="session")
def walk_131_01():
    return read_bvh(cmu_take("131_01"))
