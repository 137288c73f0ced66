"""Shared fixtures: the arms every dynamics test runs on."""

from __future__ import annotations

import math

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
