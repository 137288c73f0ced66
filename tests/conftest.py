"""Shared fixtures: the arms every dynamics test runs on, a seeded numba cache."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numba
import pytest

from detector import ArmParams

ARMS = {
    "paper": ArmParams(),
    # Other masses, radii, lengths and DH lengths, same joint structure.
    "light-long": ArmParams(
        dh_a=(0.0, 0.7, 0.55),
        dh_d=(0.35, 0.0, 0.0),
        masses=(4.0, 6.5, 1.5),
        radii=(0.08, 0.05, 0.03),
        lengths=(0.35, 0.7, 0.55),
        viscous_friction=(0.5, 1.2, 3.0),
    ),
    # Negative twist, joint offsets d2, d3 and cylinders shorter than their DH offsets.
    "offset": ArmParams(
        dh_alpha=(-math.pi / 2, 0.0, 0.0),
        dh_a=(0.0, 0.45, 0.3),
        dh_d=(0.6, 0.12, 0.05),
        masses=(20.0, 8.0, 3.0),
        radii=(0.15, 0.06, 0.05),
        lengths=(0.55, 0.4, 0.28),
        viscous_friction=(2.0, 2.0, 2.0),
        gravity=9.80665,
    ),
}


@pytest.fixture(params=list(ARMS), ids=list(ARMS))
def arm(request: pytest.FixtureRequest) -> ArmParams:
    return ARMS[request.param]


@pytest.fixture
def seeded_numba_cache(tmp_path: Path) -> Path:
    """A fresh ``NUMBA_CACHE_DIR`` holding a copy of what this checkout's package has compiled so far.

    A short episode runs here first (loading the step loop, or compiling it if no test has yet), so that
    a subprocess pointed at the copy loads the package's step loop and what else this suite has compiled
    so far, and compiles only the rest (a user's detector). It is copied, not shared, so that what the
    subprocess compiles never lands in the checkout's cache.
    """
    from detector import _numba_cache
    from detector.episode.run import EpisodeConfig, run_episode
    from detector.episode.spec import DetectorSpec

    run_episode(EpisodeConfig(duration_s=0.1, pushes=()), [DetectorSpec("momentum")])

    cache = tmp_path / "numba-cache"
    dest = cache / "collision-testbed"
    dest.mkdir(parents=True)
    if numba.config.CACHE_DIR:
        compiled = sorted((Path(numba.config.CACHE_DIR) / "collision-testbed").glob("*.nb[ic]"))
    else:
        compiled = sorted(_numba_cache.PACKAGE.rglob("__pycache__/*.nb[ic]"))
    for path in compiled:
        shutil.copy2(path, dest / path.name)
    return cache
