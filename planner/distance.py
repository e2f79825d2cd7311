"""Signed distances between capsules and convex primitives, vectorized over any batch shape.

A capsule is a segment ``p0 -> p1`` (metres) swollen by a radius; its signed distance to a
convex body is ``min_t sd(p0 + t (p1 - p0)) - radius`` over ``t in [0, 1]``, with ``sd`` the
body's signed distance function (negative inside: minus the penetration depth). ``sd`` of a
convex body is convex, so along the segment it is unimodal and a golden-section search finds
the minimum (:data:`GOLDEN_ITERATIONS` steps shrink the bracket below ``1e-9`` of the
segment, a nanometre for a 1 m segment; the search runs in the body's frame, where the
segment stays a segment); spheres, half-spaces and
capsule-capsule pairs are closed form.

Every function returns ``(distance (...), witness (..., 3), normal (..., 3))``: the signed
distance in metres, the point on the capsule's segment where it is attained, and the unit
direction in which moving that point increases the distance fastest (the gradient of the
distance with respect to the witness point). Shapes: ``p0``, ``p1`` (..., 3), radii (...) or
scalars; body parameters broadcast against the batch.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

GOLDEN_ITERATIONS = 44
"""Golden-section steps along a segment: bracket 0.618**44 ~ 6e-10 of its length."""
_INV_PHI = (np.sqrt(5.0) - 1.0) / 2.0


def _norm(v: FloatArray) -> FloatArray:
    out: FloatArray = np.sqrt(np.sum(v * v, axis=-1))
    return out


def _unit(v: FloatArray, fallback: FloatArray | None = None) -> FloatArray:
    n = _norm(v)[..., None]
    safe = np.where(n > 1e-15, n, 1.0)
    out = v / safe
    if fallback is not None:
        out = np.where(n > 1e-15, out, fallback)
    return out


def sd_box(
    points: FloatArray, centre: FloatArray, rotation: FloatArray, half: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Signed distance (...) and gradient (..., 3) of points (..., 3) to a box: ``centre``
    (..., 3), ``rotation`` (..., 3, 3) (columns: the box axes in the base frame), half
    extents ``half`` (..., 3), metres."""
    local = np.einsum("...ji,...j->...i", rotation, points - centre)
    q = np.abs(local) - half
    outside = np.maximum(q, 0.0)
    out_len = _norm(outside)
    inside = np.minimum(np.max(q, axis=-1), 0.0)
    sign = np.where(local >= 0.0, 1.0, -1.0)
    face = np.argmax(q, axis=-1)
    face_normal = np.take_along_axis(sign, face[..., None], axis=-1) * (
        np.arange(3) == face[..., None]
    )
    g_local = np.where(
        (out_len > 0.0)[..., None],
        sign * outside / np.where(out_len > 0, out_len, 1.0)[..., None],
        face_normal,
    )
    grad = np.einsum("...ij,...j->...i", rotation, g_local)
    return out_len + inside, grad


def sd_cylinder(
    points: FloatArray,
    centre: FloatArray,
    rotation: FloatArray,
    radius: FloatArray,
    half_length: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Signed distance (...) and gradient (..., 3) of points to a solid cylinder along the
    third column of ``rotation`` (..., 3, 3), ``radius`` and ``half_length`` (...), metres."""
    local = np.einsum("...ji,...j->...i", rotation, points - centre)
    rho = np.hypot(local[..., 0], local[..., 1])
    radial_dir = np.stack(
        [
            np.where(rho > 1e-15, local[..., 0] / np.where(rho > 1e-15, rho, 1.0), 1.0),
            np.where(rho > 1e-15, local[..., 1] / np.where(rho > 1e-15, rho, 1.0), 0.0),
            np.zeros_like(rho),
        ],
        axis=-1,
    )
    axial_sign = np.where(local[..., 2] >= 0.0, 1.0, -1.0)
    qr, qz = rho - radius, np.abs(local[..., 2]) - half_length
    o_r, o_z = np.maximum(qr, 0.0), np.maximum(qz, 0.0)
    out_len = np.hypot(o_r, o_z)
    inside = np.minimum(np.maximum(qr, qz), 0.0)
    axial = np.zeros_like(local)
    axial[..., 2] = axial_sign
    safe = np.where(out_len > 0.0, out_len, 1.0)
    g_out = radial_dir * (o_r / safe)[..., None] + axial * (o_z / safe)[..., None]
    g_in = np.where((qr >= qz)[..., None], radial_dir, axial)
    g_local = np.where((out_len > 0.0)[..., None], g_out, g_in)
    grad = np.einsum("...ij,...j->...i", rotation, g_local)
    return out_len + inside, grad


def box_value(local: FloatArray, half: FloatArray) -> FloatArray:
    """Signed distance of points in the box frame (value only: the search's inner loop)."""
    q = np.abs(local) - half
    out: FloatArray = _norm(np.maximum(q, 0.0)) + np.minimum(np.max(q, axis=-1), 0.0)
    return out


def cylinder_value(local: FloatArray, radius: FloatArray, half_length: FloatArray) -> FloatArray:
    """Signed distance of points in the cylinder frame (value only)."""
    qr = np.hypot(local[..., 0], local[..., 1]) - radius
    qz = np.abs(local[..., 2]) - half_length
    out: FloatArray = np.hypot(np.maximum(qr, 0.0), np.maximum(qz, 0.0)) + np.minimum(
        np.maximum(qr, qz), 0.0
    )
    return out


def _golden_min(l0: FloatArray, l1: FloatArray, value: object) -> FloatArray:
    """The t (...) in [0, 1] minimising the convex ``value(points (..., 3)) -> (...)`` along
    l0 -> l1 (..., 3): golden section, then the better of the bracket and the two ends."""
    fn = value  # a callable; typed loosely so each body passes its own parameters
    d = l1 - l0
    lo = np.zeros(l0.shape[:-1])
    hi = np.ones(l0.shape[:-1])
    a = hi - _INV_PHI * (hi - lo)
    b = lo + _INV_PHI * (hi - lo)

    def at(t: FloatArray) -> FloatArray:
        v: FloatArray = fn(l0 + t[..., None] * d)  # type: ignore[operator]
        return v

    fa, fb = at(a), at(b)
    for _ in range(GOLDEN_ITERATIONS):
        left = fa <= fb  # the minimum lies in [lo, b]
        hi = np.where(left, b, hi)
        lo = np.where(left, lo, a)
        new = np.where(left, hi - _INV_PHI * (hi - lo), lo + _INV_PHI * (hi - lo))
        fn_new = at(new)
        a, b, fa, fb = (
            np.where(left, new, b),
            np.where(left, a, new),
            np.where(left, fn_new, fb),
            np.where(left, fa, fn_new),
        )
    # the ends too: a flat or end-attained minimum is exact there
    t_all = np.stack([np.zeros_like(lo), 0.5 * (a + b), np.ones_like(lo)], axis=-1)
    vals = np.stack([at(t_all[..., i]) for i in range(3)], axis=-1)
    k = np.argmin(vals, axis=-1)
    out: FloatArray = np.take_along_axis(t_all, k[..., None], axis=-1)[..., 0]
    return out


def _to_local(p: FloatArray, centre: FloatArray, rotation: FloatArray) -> FloatArray:
    out: FloatArray = np.einsum("...ji,...j->...i", rotation, p - centre)
    return out


def capsule_box(
    p0: FloatArray,
    p1: FloatArray,
    radius: FloatArray | float,
    centre: FloatArray,
    rotation: FloatArray,
    half: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Capsule vs box (see :func:`sd_box`); the search runs in the box frame."""
    l0, l1 = _to_local(p0, centre, rotation), _to_local(p1, centre, rotation)
    t = _golden_min(l0, l1, lambda x: box_value(x, half))
    w = p0 + t[..., None] * (p1 - p0)
    val, g = sd_box(w, centre, rotation, half)
    return val - radius, w, g


def capsule_cylinder(
    p0: FloatArray,
    p1: FloatArray,
    radius: FloatArray | float,
    centre: FloatArray,
    rotation: FloatArray,
    cyl_radius: FloatArray,
    half_length: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Capsule vs solid cylinder (see :func:`sd_cylinder`); the search runs in its frame."""
    l0, l1 = _to_local(p0, centre, rotation), _to_local(p1, centre, rotation)
    cr, hl = np.asarray(cyl_radius), np.asarray(half_length)
    t = _golden_min(l0, l1, lambda x: cylinder_value(x, cr, hl))
    w = p0 + t[..., None] * (p1 - p0)
    val, g = sd_cylinder(w, centre, rotation, cr, hl)
    return val - radius, w, g


def closest_on_segment(p0: FloatArray, p1: FloatArray, x: FloatArray) -> FloatArray:
    """The point of each segment p0 -> p1 (..., 3) closest to x (..., 3)."""
    d = p1 - p0
    dd = np.sum(d * d, axis=-1)
    t = np.clip(np.sum((x - p0) * d, axis=-1) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    out: FloatArray = p0 + t[..., None] * d
    return out


def capsule_sphere(
    p0: FloatArray,
    p1: FloatArray,
    radius: FloatArray | float,
    centre: FloatArray,
    sphere_radius: FloatArray | float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Capsule vs sphere, closed form."""
    w = closest_on_segment(p0, p1, centre)
    v = w - centre
    fallback = np.broadcast_to(np.array([0.0, 0.0, 1.0]), v.shape)
    return _norm(v) - radius - sphere_radius, w, _unit(v, fallback)


def capsule_halfspace(
    p0: FloatArray,
    p1: FloatArray,
    radius: FloatArray | float,
    point: FloatArray,
    normal: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Capsule vs the half-space ``(x - point) . normal <= 0`` (``normal`` unit): the lower
    end of the segment, closed form."""
    s0 = np.sum((p0 - point) * normal, axis=-1)
    s1 = np.sum((p1 - point) * normal, axis=-1)
    first = s0 <= s1
    w = np.where(first[..., None], p0, p1)
    n = np.broadcast_to(normal, w.shape)
    return np.minimum(s0, s1) - radius, w, n.copy()


def segment_segment(
    p0: FloatArray, p1: FloatArray, q0: FloatArray, q1: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Closest points (..., 3) of segments p0 -> p1 and q0 -> q1 (Ericson, Real-Time Collision
    Detection, 5.1.9), vectorized; degenerate segments are points."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.sum(d1 * d1, axis=-1)
    e = np.sum(d2 * d2, axis=-1)
    f = np.sum(d2 * r, axis=-1)
    c = np.sum(d1 * r, axis=-1)
    b = np.sum(d1 * d2, axis=-1)
    eps = 1e-18
    a_ok, e_ok = a > eps, e > eps
    safe_a = np.where(a_ok, a, 1.0)
    safe_e = np.where(e_ok, e, 1.0)
    denom = a * e - b * b
    general = np.where(
        denom > 1e-12 * a * e, (b * f - c * e) / np.where(denom > 0, denom, 1.0), 0.0
    )
    s = np.where(e_ok, np.clip(general, 0.0, 1.0), np.clip(-c / safe_a, 0.0, 1.0))
    t = np.where(e_ok, (b * s + f) / safe_e, 0.0)
    t_low, t_high = t < 0.0, t > 1.0
    t = np.clip(t, 0.0, 1.0)
    s = np.where(e_ok & t_low, np.clip(-c / safe_a, 0.0, 1.0), s)
    s = np.where(e_ok & t_high, np.clip((b - c) / safe_a, 0.0, 1.0), s)
    # a point-like first segment: s = 0, t from the point's projection
    s = np.where(a_ok, s, 0.0)
    t = np.where(a_ok, t, np.where(e_ok, np.clip(f / safe_e, 0.0, 1.0), 0.0))
    return p0 + s[..., None] * d1, q0 + t[..., None] * d2


def capsule_capsule(
    p0: FloatArray,
    p1: FloatArray,
    r1: FloatArray | float,
    q0: FloatArray,
    q1: FloatArray,
    r2: FloatArray | float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Capsule vs capsule: (distance, witness on the first, witness on the second, normal
    from the second towards the first)."""
    a, b = segment_segment(p0, p1, q0, q1)
    v = a - b
    fallback = np.broadcast_to(np.array([0.0, 0.0, 1.0]), v.shape)
    return _norm(v) - r1 - r2, a, b, _unit(v, fallback)
