import os

import numpy as np
import pytest
from hypothesis import settings

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20201)


# Property tests are deterministic (CI must not be flaky) and few: a couple of seconds
# in all. Hypothesis draws its examples from a fixed seed and keeps no database.
settings.register_profile(
    "armvision", derandomize=True, database=None, deadline=None, max_examples=40
)
settings.load_profile("armvision")
