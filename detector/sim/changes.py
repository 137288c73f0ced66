"""Changes of the simulated arm that the detectors are not told about (the "unknown dynamics").

They act on MuJoCo's model only, never on any :class:`ArmParams` a controller or detector holds:

- a payload (a point mass) attached at the end-effector at a given time;
- viscous friction rising linearly over the run (wear);
- Coulomb friction (MuJoCo ``frictionloss``), unknown to every model (the adaptive residual learns a smooth
  ``f_c tanh(qd / w)`` for it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from detector._validate import flag, non_negative, per_joint, positive
from detector.exceptions import InvalidParameterError
from detector.robot.arm import ArmParams
from detector.robot.description import SerialArm

__all__ = ["ArmChanges"]

_PER_JOINT = ("viscous_friction_rate", "coulomb_friction")


@dataclass(frozen=True)
class ArmChanges:
    """What happens to the simulated arm during an episode (an arm of any number n of joints).

    The per-joint fields take n numbers, or one number for every joint: a single number is kept as a
    1-tuple, a list as the user gave it, and :meth:`per_joint` expands and checks them against an arm's n
    (the arm is not known here).

    Attributes:
        payload_mass_kg: mass of the payload attached at the end-effector [kg] (the issue's default 2 kg
            in the payload scenarios); 0 for none.
        payload_at_s: when it is attached [s].
        viscous_friction_rate: increase of each joint's f_v per second [N m s/rad per s], from the arm's
            own f_v at t = 0 (eq. 2.2's f_v drifting: wear).
        coulomb_friction: Coulomb friction of each joint [N m] (MuJoCo ``frictionloss``).
        payload_announced: the detectors are told, at ``payload_at_s``, that the load changes (as a real
            robot is told it grasped something; not what it weighs): the adaptive residual opens its
            adaptation for ``announce_window_s``, and alarms that begin in that window are the announced
            load's, not false alarms. Unannounced (the default), the payload is what a collision detector
            is for: its alarm counts as an unexpected load, apart from false alarms.
        announce_window_s: how long an announced change keeps the adaptation open [s] (3 s: the adaptive
            residual's own re-arm time, after which an unannounced load is learned too).
    """

    payload_mass_kg: float = 0.0
    payload_at_s: float = 0.0
    viscous_friction_rate: tuple[float, ...] = (0.0,)
    coulomb_friction: tuple[float, ...] = (0.0,)
    payload_announced: bool = False
    announce_window_s: float = 3.0

    def __post_init__(self) -> None:
        owner = "ArmChanges"
        for name in ("payload_mass_kg", "payload_at_s"):
            object.__setattr__(self, name, non_negative(owner, name, getattr(self, name)))
        object.__setattr__(self, "payload_announced", flag(owner, "payload_announced", self.payload_announced))
        object.__setattr__(self, "announce_window_s", positive(owner, "announce_window_s", self.announce_window_s))
        for name in _PER_JOINT:
            values = per_joint(owner, name, getattr(self, name), minimum=0.0, strict=False)
            object.__setattr__(self, name, (values,) if isinstance(values, float) else values)

    @property
    def has_payload(self) -> bool:
        return self.payload_mass_kg > 0.0

    def load_changes(self) -> tuple[tuple[float, bool], ...]:
        """The episode's load changes as ``(time [s], announced)``: the payload's, if any."""
        return ((self.payload_at_s, self.payload_announced),) if self.has_payload else ()

    def announcements(self) -> tuple[tuple[float, float], ...]:
        """What the detectors are told: ``(from [s], to [s])`` windows of announced load changes."""
        return tuple((t, t + self.announce_window_s) for t, announced in self.load_changes() if announced)

    def per_joint(self, n: int) -> ArmChanges:
        """These changes with both per-joint fields written out for an n-joint arm.

        Raises:
            InvalidParameterError: a field has neither 1 nor n entries, naming the field.
        """
        expanded = {}
        for name in _PER_JOINT:
            values = getattr(self, name)
            values = values * n if len(values) == 1 else per_joint("ArmChanges", name, values, n)
            expanded[name] = values
        return replace(self, **expanded)

    def viscous_friction_rates(self, n: int) -> tuple[float, ...]:
        """:attr:`viscous_friction_rate` for an n-joint arm [N m s/rad per s]."""
        return self.per_joint(n).viscous_friction_rate

    def coulomb_frictions(self, n: int) -> tuple[float, ...]:
        """:attr:`coulomb_friction` for an n-joint arm [N m]."""
        return self.per_joint(n).coulomb_friction

    def coulomb_of(self, arm: SerialArm) -> tuple[float, ...]:
        """Each joint's Coulomb level of the simulated arm [N m]: its description's plus these changes'."""
        return tuple(float(a + b) for a, b in zip(arm.coulomb_friction, self.coulomb_frictions(arm.n), strict=True))

    def viscous_friction_at(self, arm: ArmParams | SerialArm, t: float) -> tuple[float, ...]:
        """Each joint's f_v at time t [N m s/rad]: ``f_v(t) = f_v(0) + rate t``."""
        fv0 = arm.viscous_friction
        rates = self.viscous_friction_rates(len(fv0))
        return tuple(f + r * t for f, r in zip(fv0, rates, strict=True))

    def arm_at(self, arm: ArmParams | SerialArm, t: float) -> ArmParams | SerialArm:
        """The simulated arm's description at time t (payload and drifted f_v; Coulomb friction has none).

        An :class:`ArmParams` keeps its form (``payload_mass`` and ``viscous_friction`` replaced); a
        :class:`SerialArm` gets the payload as a point mass at its ``ee`` point and the new f_v.
        """
        attached = self.has_payload and t >= self.payload_at_s
        fv = self.viscous_friction_at(arm, t)
        if isinstance(arm, SerialArm):
            out = arm.with_friction(fv)
            return out.with_payload(self.payload_mass_kg) if attached else out
        payload = arm.payload_mass + (self.payload_mass_kg if attached else 0.0)
        if not math.isfinite(payload):  # pragma: no cover - both terms are validated
            raise InvalidParameterError(f"payload mass {payload!r}")
        return replace(arm, payload_mass=payload, viscous_friction=fv)
