"""ArmParams: the paper's defaults, the inertias they imply, and clear errors for non-physical values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from detector import ArmParams, InvalidParameterError, link_inertias


def test_defaults_are_the_papers_tables() -> None:
    p = ArmParams()
    assert p.dh_alpha == (math.pi / 2, 0.0, 0.0)
    assert p.dh_a == (0.0, 0.5, 0.4)
    assert p.dh_d == (0.5, 0.0, 0.0)
    assert p.masses == (15.0, 10.0, 5.0)
    assert p.radii == (0.2, 0.1, 0.1)
    assert p.lengths == (0.5, 0.5, 0.4)
    assert p.viscous_friction == (2.0, 2.0, 2.0)
    assert p.q_home == (math.pi / 2, 0.0, math.pi / 2)


def test_cylinder_inertias_of_the_paper_arm() -> None:
    l1, l2, l3 = link_inertias(ArmParams())
    # Link 1 stands along z: m r^2 / 2 = 0.3 about z, m (3 r^2 + L^2) / 12 = 0.4625 across.
    np.testing.assert_allclose(np.diag(l1.inertia_com), [0.4625, 0.4625, 0.3], atol=1e-15)
    np.testing.assert_allclose(l1.com, [0.0, 0.0, 0.25], atol=0)
    # Links 2 and 3 lie along x.
    np.testing.assert_allclose(np.diag(l2.inertia_com), [0.05, 0.7 / 3, 0.7 / 3], atol=1e-15)
    np.testing.assert_allclose(l2.com, [0.25, 0.0, 0.0], atol=0)
    np.testing.assert_allclose(np.diag(l3.inertia_com), [0.025, 0.95 / 12, 0.95 / 12], atol=1e-15)
    np.testing.assert_allclose(l3.com, [0.2, 0.0, 0.0], atol=0)


def test_payload_merges_into_link3() -> None:
    base = link_inertias(ArmParams())[2]
    loaded = link_inertias(ArmParams(payload_mass=2.0))[2]
    assert loaded.mass == pytest.approx(7.0)
    # Centre of mass of 5 kg at x = 0.2 and 2 kg at x = 0.4.
    np.testing.assert_allclose(loaded.com, [(5 * 0.2 + 2 * 0.4) / 7, 0.0, 0.0], atol=1e-15)
    # Inertia about the body origin simply adds m_p |p|^2 across the link.
    np.testing.assert_allclose(
        loaded.inertia_origin(), base.inertia_origin() + 2.0 * 0.16 * np.diag([0.0, 1.0, 1.0]), atol=1e-14
    )


def test_scales_apply_per_link() -> None:
    nominal = link_inertias(ArmParams())
    scaled = link_inertias(ArmParams(mass_scale=(1.3, 1.3, 1.3), com_scale=(1.0, 1.3, 1.0), inertia_scale=(1, 1, 0.7)))
    assert scaled[1].mass == pytest.approx(13.0)
    np.testing.assert_allclose(scaled[1].com, np.array(nominal[1].com) * 1.3, atol=1e-15)
    np.testing.assert_allclose(scaled[2].inertia_com, np.array(nominal[2].inertia_com) * 0.7, atol=1e-15)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("masses", (15.0, -1.0, 5.0), r"masses\[1\] must be > 0"),
        ("masses", (15.0, 0.0, 5.0), r"masses\[1\] must be > 0"),
        ("radii", (0.2, 0.1, float("nan")), r"radii\[2\] must be finite"),
        ("lengths", (0.0, 0.5, 0.4), r"lengths\[0\] must be > 0"),
        ("lengths", (0.5, 0.4), r"lengths must have 3 entries"),
        ("viscous_friction", (2.0, -2.0, 2.0), r"viscous_friction\[1\] must be >= 0"),
        ("dh_a", (0.0, float("inf"), 0.4), r"dh_a\[1\] must be finite"),
        ("gravity", float("nan"), r"gravity must be finite"),
        ("payload_mass", -2.0, r"payload_mass must be >= 0"),
        ("mass_scale", (1.0, 1.0, 0.0), r"mass_scale\[2\] must be > 0"),
        ("masses", "heavy", r"masses must be 3 numbers"),
    ],
)
def test_bad_params_name_the_field(field: str, value: object, message: str) -> None:
    with pytest.raises(InvalidParameterError, match=message):
        ArmParams(**{field: value})


def test_link_without_direction_is_rejected() -> None:
    with pytest.raises(InvalidParameterError, match=r"dh_a\[1\] and dh_d\[1\] are both 0"):
        ArmParams(dh_a=(0.0, 0.0, 0.4))


CHAINS = [1, 2, 6, 7]


@pytest.mark.parametrize("n", CHAINS)
def test_random_chain_is_seeded_and_sized(n: int) -> None:
    from detector import random_chain

    arm = random_chain(n, seed=n)
    assert arm == random_chain(n, seed=n) and arm != random_chain(n, seed=n + 100)
    desc = arm.description()
    assert (arm.n, desc.n, len(desc.links), len(desc.points)) == (n, n, n, n + 1)
    assert [p.name for p in desc.points] == [*(f"link{i + 1}" for i in range(n)), "ee"]


@pytest.mark.parametrize("n", [3, *CHAINS])
def test_contact_points_lie_on_the_link_surfaces_at_mid_length(n: int) -> None:
    from detector import random_chain

    arm = ArmParams() if n == 3 else random_chain(n, seed=n)
    for i in range(arm.n):
        point, axis = arm.contact_point(i), arm.link_axis(i)
        along = point @ axis
        np.testing.assert_allclose(along, arm.lengths[i] / 2.0, atol=1e-15)
        np.testing.assert_allclose(np.linalg.norm(point - along * axis), arm.radii[i], atol=1e-15)
    np.testing.assert_allclose(arm.description().ee.position, arm.ee_offset(), atol=0)


@pytest.mark.parametrize("n", [3, *CHAINS])
def test_mujoco_reads_the_masses_and_the_home_pose(n: int) -> None:
    """MuJoCo's subtree mass and its end-effector at q_home against the DH table composed by hand."""
    import mujoco

    from detector import load_model, random_chain

    arm = ArmParams() if n == 3 else random_chain(n, seed=n)
    model = load_model(arm)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(model.body_subtreemass[0], sum(arm.masses), atol=1e-12)
    # Standard DH: T = prod Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i); the ee is the origin of DH frame n.
    t = np.eye(4)
    for q, d, a, alpha in zip(arm.q_home, arm.dh_d, arm.dh_a, arm.dh_alpha, strict=True):
        cq, sq, ca, sa = math.cos(q), math.sin(q), math.cos(alpha), math.sin(alpha)
        t = t @ np.array(
            [[cq, -sq * ca, sq * sa, a * cq], [sq, cq * ca, -cq * sa, a * sq], [0, sa, ca, d], [0, 0, 0, 1]]
        )
    np.testing.assert_allclose(data.site("ee").xpos, t[:3, 3], atol=1e-14)


def test_random_chain_refuses_a_bad_size() -> None:
    from detector import random_chain

    with pytest.raises(InvalidParameterError, match="random_chain needs a whole number of joints >= 1, got 0"):
        random_chain(0)
