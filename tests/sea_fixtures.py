"""The SEA testbed plant and its simulator, shared by the SEA doctor's test files
(``from sea_fixtures import plant, sim``; one instance per test module)."""

from __future__ import annotations

import pytest

from exo_opt import System
from exo_opt.actuators.simulation import Simulator
from exo_opt.diagnosis import SEAPlant

from conftest import URDF


@pytest.fixture(scope="module")
def plant():
    return SEAPlant.from_system(System.from_urdf(URDF / "sea_testbed.urdf"))


@pytest.fixture(scope="module")
def sim(plant):
    return Simulator(plant.model)
