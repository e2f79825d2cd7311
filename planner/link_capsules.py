"""Capsules that enclose the UR link collision meshes: the robot's collision geometry.

One capsule (a segment and a radius: every point within the radius of the segment) per link,
in the DH frame the link moves with (frame 0: the base, frame i: link i, see
:func:`planner.kinematics.frame_chain`), metres. Fitted by ``benchmarks/fit_link_capsules.py``
around the ``<collision>`` STL meshes of ROS-Industrial's ``ur_description`` as shipped in
``example-robot-data`` (UR3, UR5, UR10; the CB3 arms), radius padded by 0.5 mm; the enclosure
is measured by ``tests/test_collision_geometry.py`` (every mesh vertex inside its capsule, and
a capsule is convex, so it holds the whole mesh). Capsule distances are closed form and
vectorize over all samples, where a mesh-mesh query is one call per sample.

The e-Series and UR20/UR30 have no collision meshes there: :func:`link_capsules` refuses
them (a world with obstacles needs measured geometry, not a guess).

Pairs never checked against each other (:data:`EXCLUDED_PAIRS`): adjacent links (they touch
at their joint, as UR and MoveIt exclude them), and the three pairs one joint apart whose
enclosing capsules overlap through that joint at (nearly) every configuration: base and upper
arm (over the shoulder), forearm and wrist 2, wrist 1 and wrist 3 (across wrist 2). The test
measures that these pairs are within 10 mm at >= 80 % of random configurations (or within
20 mm at every one), so they cannot be told apart from the enclosure's own overlap.
"""

from __future__ import annotations

from .errors import ScenarioError

LINK_NAMES: tuple[str, ...] = (
    "base", "shoulder", "upper_arm", "forearm", "wrist_1", "wrist_2", "wrist_3",
)  # fmt: skip
"""Names of the link capsules, in DH-frame order (as the URDF's ``*_link`` minus ``_link``)."""

Capsule = tuple[int, tuple[float, float, float], tuple[float, float, float], float]
"""(DH frame, segment start (3,) m, segment end (3,) m, radius m)."""

LINK_CAPSULES: dict[str, tuple[Capsule, ...]] = {
    "ur3": (
        (0, (0.00002, -0.00023, 0.03105), (-0.00322, 0.03128, 0.02271), 0.07162),
        (1, (-0.00037, -0.00813, 0.00104), (-0.00178, -0.00718, 0.00495), 0.07439),
        (2, (0.00791, -0.00000, 0.11144), (0.24406, -0.00000, 0.11144), 0.07347),
        (3, (0.00119, -0.00006, 0.03350), (0.21632, -0.00006, 0.03350), 0.05709),
        (4, (-0.00053, -0.00419, 0.00128), (-0.00120, -0.00372, 0.00208), 0.05308),
        (5, (-0.00002, 0.00310, -0.00072), (-0.00002, 0.00404, -0.00072), 0.05314),
        (6, (-0.00009, 0.00191, -0.02176), (-0.00010, 0.00120, -0.02173), 0.03813),
    ),
    "ur5": (
        (0, (-0.00003, -0.00220, 0.00642), (-0.00003, 0.03626, 0.00642), 0.07451),
        (1, (-0.00023, -0.00435, 0.00015), (-0.00023, -0.00435, 0.01343), 0.08515),
        (2, (0.00032, -0.00039, 0.13158), (0.42460, -0.00039, 0.13158), 0.08564),
        (3, (0.39123, 0.00099, 0.04595), (-0.00734, 0.00009, 0.00977), 0.06547),
        (4, (0.00023, -0.00116, -0.00209), (0.00019, -0.00080, -0.00206), 0.06322),
        (5, (0.00015, 0.00051, -0.00217), (0.00015, 0.00172, -0.00217), 0.06324),
        (6, (0.00000, -0.00283, -0.02123), (0.00000, -0.00038, -0.02123), 0.04097),
    ),
    "ur10": (
        (0, (-0.00001, -0.03450, 0.01906), (-0.00001, 0.03447, 0.01906), 0.07881),
        (1, (0.00147, -0.02821, 0.00985), (-0.00062, 0.01630, 0.02118), 0.10473),
        (2, (0.62461, -0.00055, 0.16904), (0.03917, -0.00089, 0.16810), 0.11159),
        (3, (0.01760, 0.00009, 0.05390), (0.58151, 0.00009, 0.05390), 0.08524),
        (4, (-0.00000, -0.00657, 0.00647), (-0.00000, -0.00104, 0.00647), 0.07263),
        (5, (0.00015, 0.00075, 0.00603), (0.00015, 0.00617, 0.00603), 0.07268),
        (6, (-0.00077, -0.00100, -0.02211), (0.00002, -0.00100, -0.02211), 0.04631),
    ),
}  # fmt: skip
"""Model name -> one capsule per link (base .. wrist 3), in that link's DH frame, metres."""

EXCLUDED_PAIRS: frozenset[tuple[int, int]] = frozenset(
    {(i, i + 1) for i in range(6)} | {(0, 2), (3, 5), (4, 6)}
)
"""Link index pairs (i < j) left out of the self-collision check (see the module docstring)."""

SOURCE = (
    "capsules enclosing the example-robot-data ur_description collision meshes "
    "(benchmarks/fit_link_capsules.py)"
)


def link_capsules(model: str) -> tuple[Capsule, ...]:
    """The link capsules of ``model``.

    Raises:
        ScenarioError: no measured collision geometry for that arm (key ``robot.model``).
    """
    try:
        return LINK_CAPSULES[model]
    except KeyError:
        raise ScenarioError(
            f"obstacles need the arm's collision geometry, measured for {', '.join(LINK_CAPSULES)} "
            f"only (capsules enclosing the ur_description meshes); the {model} has none",
            key="robot.model",
        ) from None
