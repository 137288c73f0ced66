"""Changes of the simulated arm that the detectors are not told about (the "unknown dynamics").

They act on MuJoCo's model only, never on any :class:`ArmParams` a controller or detector holds:

- a payload (a point mass) attached at the end-effector at a given time;
- viscous friction rising linearly over the run (wear);
- Coulomb friction (MuJoCo ``frictionloss``), which no detector's model contains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from detector._validate import fail, non_negative, show, vector
from detector.exceptions import InvalidParameterError
from detector.robot.arm import ArmParams

__all__ = ["ArmChanges"]


@dataclass(frozen=True)
class ArmChanges:
    """What happens to the simulated arm during an episode.

    Attributes:
        payload_mass_kg: mass of the payload attached at the end-effector [kg] (the issue's default 2 kg
            in the payload scenarios); 0 for none.
        payload_at_s: when it is attached [s].
        viscous_friction_rate: increase of each joint's f_v per second [N m s/rad per s], from the arm's
            own f_v at t = 0.
        coulomb_friction: Coulomb friction of each joint [N m] (MuJoCo ``frictionloss``).
    """

    payload_mass_kg: float = 0.0
    payload_at_s: float = 0.0
    viscous_friction_rate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    coulomb_friction: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        owner = "ArmChanges"
        for name in ("payload_mass_kg", "payload_at_s"):
            object.__setattr__(self, name, non_negative(owner, name, getattr(self, name)))
        for name in ("viscous_friction_rate", "coulomb_friction"):
            values = vector(owner, name, getattr(self, name), broadcast=True)
            for i, v in enumerate(values):
                if v < 0.0:
                    raise fail(owner, f"{name}[{i}]", f"must be >= 0, got {show(v)}")
            object.__setattr__(self, name, values)

    @property
    def has_payload(self) -> bool:
        return self.payload_mass_kg > 0.0

    def viscous_friction_at(self, arm: ArmParams, t: float) -> tuple[float, float, float]:
        """Each joint's f_v at time t [N m s/rad]."""
        return tuple(f + r * t for f, r in zip(arm.viscous_friction, self.viscous_friction_rate, strict=True))  # type: ignore[return-value]

    def arm_at(self, arm: ArmParams, t: float) -> ArmParams:
        """The simulated arm's description at time t (payload and drifted f_v; Coulomb friction has none)."""
        payload = arm.payload_mass + (self.payload_mass_kg if self.has_payload and t >= self.payload_at_s else 0.0)
        if not math.isfinite(payload):  # pragma: no cover - both terms are validated
            raise InvalidParameterError(f"payload mass {payload!r}")
        return replace(arm, payload_mass=payload, viscous_friction=self.viscous_friction_at(arm, t))
