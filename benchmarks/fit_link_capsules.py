"""Fit one capsule per link around the UR collision meshes of ``example-robot-data``.

Prints the rows of :data:`planner.link_capsules.LINK_CAPSULES`. Every link's collision mesh
(the URDF's ``<collision>`` STL, loaded through pinocchio's geometry model and coal) is put in
its DH frame (the offsets of :func:`urtraj.arm_visual.link_offsets`, verified against the DH
model), and for each candidate axis (the DH frame axes and the principal axes of the
vertices) the smallest-volume capsule around that axis holding every vertex is taken:
radius from the smallest circle around the projected vertices (Nelder-Mead), segment ends
from ``a <= min(s + h)``, ``b >= max(s - h)`` with ``h = sqrt(r^2 - rho^2)``. The radius is
then rounded up by :data:`PAD_M`. ``tests/test_collision_geometry.py`` measures the enclosure
(every mesh vertex inside its capsule; a capsule is convex, so it holds the whole mesh).

Run: ``python benchmarks/fit_link_capsules.py`` (needs pinocchio, coal, example-robot-data).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

PAD_M = 0.0005
"""Added to every fitted radius, m (covers the table's printed rounding many times over)."""


def link_vertices(name: str) -> list[np.ndarray]:
    """The collision-mesh vertices (V, 3) of every link of UR model ``name`` in its DH frame."""
    import pinocchio as pin

    from planner.robot import ROBOTS
    from urtraj.arm_visual import URDF_LINKS, link_offsets, share_folder

    share = share_folder()
    if share is None:
        raise SystemExit("example-robot-data is not installed")
    urdf = share / f"example-robot-data/robots/ur_description/urdf/{name}_robot.urdf"
    model = pin.buildModelFromUrdf(str(urdf))
    offsets, _ = link_offsets(ROBOTS[name], model, URDF_LINKS)
    geom = pin.buildGeomFromUrdf(
        model, str(urdf), pin.GeometryType.COLLISION, package_dirs=[str(share)]
    )
    out = []
    for i, link in enumerate(URDF_LINKS):
        objs = [g for g in geom.geometryObjects if model.frames[g.parentFrame].name == link]
        pts = []
        for g in objs:
            v = np.asarray(g.geometry.vertices()) * np.asarray(g.meshScale)
            t = offsets[i] @ g.placement.homogeneous
            pts.append(v @ t[:3, :3].T + t[:3, 3])
        out.append(np.concatenate(pts))
    return out


def _fit_axis(p: np.ndarray, axis: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, float]:
    axis = axis / np.linalg.norm(axis)
    a = np.cross(axis, [1.0, 0.0, 0.0])
    if np.linalg.norm(a) < 0.1:
        a = np.cross(axis, [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(axis, a)
    xy = np.stack([p @ a, p @ b], axis=1)
    s = p @ axis

    def spread(c: np.ndarray) -> float:
        return float(np.max(np.linalg.norm(xy - c, axis=1)))

    c = xy.mean(axis=0)
    for _ in range(3):
        c = minimize(spread, c, method="Nelder-Mead", options={"xatol": 1e-8, "fatol": 1e-10}).x
    rho = np.linalg.norm(xy - c, axis=1)
    best: tuple[float, np.ndarray, np.ndarray, float] | None = None
    for r in np.linspace(rho.max(), 1.6 * rho.max(), 49):
        h = np.sqrt(np.maximum(r * r - rho * rho, 0.0))
        lo, hi = float(np.max(s - h)), float(np.min(s + h))
        start = min(hi, lo)
        length = max(lo - start, 0.0)
        volume = np.pi * r * r * length + 4.0 / 3.0 * np.pi * r**3
        if best is None or volume < best[0]:
            centre = c[0] * a + c[1] * b
            best = (volume, centre + start * axis, centre + lo * axis, float(r))
    assert best is not None
    return best


def fit_capsule(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Smallest-volume capsule (p0, p1, radius) found around the points (V, 3)."""
    _, vecs = np.linalg.eigh(np.cov((p - p.mean(axis=0)).T))
    axes = [*np.eye(3), *vecs.T]
    _, p0, p1, r = min((_fit_axis(p, ax) for ax in axes), key=lambda t: t[0])
    return p0, p1, r + PAD_M


def main() -> None:
    for name in ("ur3", "ur5", "ur10"):
        print(f'    "{name}": (')
        for frame, pts in enumerate(link_vertices(name)):
            p0, p1, r = fit_capsule(pts)
            print(
                f"        ({frame}, ({p0[0]:.5f}, {p0[1]:.5f}, {p0[2]:.5f}), "
                f"({p1[0]:.5f}, {p1[1]:.5f}, {p1[2]:.5f}), {r + 1e-5:.5f}),"
            )
        print("    ),")


if __name__ == "__main__":
    main()
