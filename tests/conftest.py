from __future__ import annotations

import pytest
from synthetic import walker

from torchtexture import read_bvh
from torchtexture.data import cmu_take
from torchtexture.physics import build_humanoid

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


@pytest.fixture(scope="module")
def skel():
    """The small synthetic walker skeleton of tests/synthetic.py."""
    return walker()


@pytest.fixture(scope="module")
def humanoid(skel):
    """A MuJoCo humanoid built from ``skel``."""
    return build_humanoid(skel)
