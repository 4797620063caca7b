"""Small vectorised rigid-body helpers, for vectors row-first (``(..., 3)``) and, the ``_c``
functions, component-first (``(3, ...)``, the component axis first and the grid last, as the
model keeps its arrays).

Every row-first function broadcasts over leading axes and works on complex arrays too (the models are
differentiated by complex step), so norms are written as ``sqrt(sum(x**2))``, never ``abs``.
"""
import numpy as np


def skew(v):
    """Cross-product matrices ``[v]x``, shape ``(..., 3, 3)`` for ``v`` of shape ``(..., 3)``."""
    v = np.asarray(v)
    out = np.zeros(v.shape[:-1] + (3, 3), dtype=v.dtype)
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def condition_number(J):
    """2-norm condition numbers of square matrices ``J`` (..., k, k); ``inf`` where singular.

    From the eigenvalues of ``J^T J`` (faster than an SVD on a batch; relative error ~1e-8
    at the condition numbers the singularity limit uses; the product by matmul: 2x einsum's
    speed on 6 x 6).
    """
    with np.errstate(all='ignore'):
        eig = np.linalg.eigvalsh(np.swapaxes(J, -1, -2) @ J)
        cond = np.sqrt(eig[..., -1] / eig[..., 0])
    return np.where(np.isfinite(cond) & (eig[..., 0] > 0), cond, np.inf)


def dot(a, b):
    """Row-wise dot product over the last axis (broadcasting; einsum: about 4x faster than
    ``sum(a * b, -1)`` on (N, 15, 3) arrays, no temporary)."""
    return np.einsum('...i,...i->...', a, b)


def row_min(x):
    """``x.min(axis=-1)`` of a (N, k) array, column by column: numpy's reduction over a
    short last axis is ~15x slower (4001 x 6: 0.01 ms against 0.17 ms); NaN propagates
    alike."""
    out = np.minimum(x[:, 0], x[:, 1]) if x.shape[1] > 1 else x[:, 0].copy()
    for k in range(2, x.shape[1]):
        np.minimum(out, x[:, k], out=out)
    return out


def row_max(x):
    """``x.max(axis=-1)`` of a (N, k) array, column by column (see :func:`row_min`)."""
    out = np.maximum(x[:, 0], x[:, 1]) if x.shape[1] > 1 else x[:, 0].copy()
    for k in range(2, x.shape[1]):
        np.maximum(out, x[:, k], out=out)
    return out


def cross(a, b):
    """Cross product over the last axis (broadcasting), componentwise: ``np.cross`` spends
    most of its time on axis bookkeeping for the model's (N, 6, 3) arrays."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def norm(a):
    """Euclidean norm over the last axis (complex-step safe)."""
    return np.sqrt(dot(a, a))


def rot_z(phi):
    """Rotations about the local z axis, shape ``(..., 3, 3)``."""
    phi = np.asarray(phi)
    c, s = np.cos(phi), np.sin(phi)
    out = np.zeros(phi.shape + (3, 3), dtype=np.result_type(phi, float))
    out[..., 0, 0] = c
    out[..., 0, 1] = -s
    out[..., 1, 0] = s
    out[..., 1, 1] = c
    out[..., 2, 2] = 1.0
    return out


def axis_angle(axis, angle):
    """Rodrigues rotation matrices about unit ``axis`` by ``angle``."""
    k = skew(axis)
    angle = np.asarray(angle)[..., None, None]
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def vee_log(rotation):
    """Rotation vector of rotation matrices (``log`` map), for small to moderate angles."""
    from scipy.spatial.transform import Rotation
    flat = np.asarray(rotation).reshape(-1, 3, 3)
    return Rotation.from_matrix(flat).as_rotvec().reshape(np.shape(rotation)[:-2] + (3,))


def segment_distances(a0, a1, b0, b1):
    """Smallest distance between segments ``a0-a1`` and ``b0-b1`` (Ericson, 5.1.9).

    All inputs ``(..., 3)`` real; returns ``(...)``. Computed component by component on
    contiguous copies (:func:`segment_distances_c`)."""
    return segment_distances_c(*(np.ascontiguousarray(np.moveaxis(x, -1, 0))
                                 for x in np.broadcast_arrays(a0, a1, b0, b1)))


def dot_c(a, b):
    """Dot product of component-first vectors (3, ...) -> (...)."""
    out = a[0] * b[0]
    out += a[1] * b[1]
    out += a[2] * b[2]
    return out


def segment_distances_c(a0, a1, b0, b1):
    """:func:`segment_distances` of component-first segment ends ``(3, ...)``: each
    component a contiguous row (the arithmetic of a (..., 3) layout runs over strided
    data, ~5x slower)."""
    d1 = a1 - a0
    d2 = b1 - b0
    r = a0 - b0

    a = dot_c(d1, d1)
    e = dot_c(d2, d2)
    f = dot_c(d2, r)
    c = dot_c(d1, r)
    b = dot_c(d1, d2)
    denom = a * e - b * b
    with np.errstate(divide='ignore', invalid='ignore'):
        s = np.where(denom > 1e-15 * a * e,
                     np.minimum(np.maximum((b * f - c * e) / denom, 0.0), 1.0), 0.0)
        t = (b * s + f) / e
        s = np.where(t < 0.0, np.minimum(np.maximum(-c / a, 0.0), 1.0),
                     np.where(t > 1.0, np.minimum(np.maximum((b - c) / a, 0.0), 1.0), s))
    t = np.minimum(np.maximum(t, 0.0), 1.0)
    diff = r + d1 * s - d2 * t
    return np.sqrt(dot_c(diff, diff))


def cross_c(a, b, out=None):
    """Cross product of component-first vectors (3, ...), into ``out`` if given (no
    stacking copy)."""
    if out is None:
        out = np.empty(np.broadcast_shapes(a.shape, b.shape), np.result_type(a, b))
    np.multiply(a[1], b[2], out=out[0])
    out[0] -= a[2] * b[1]
    np.multiply(a[2], b[0], out=out[1])
    out[1] -= a[0] * b[2]
    np.multiply(a[0], b[1], out=out[2])
    out[2] -= a[1] * b[0]
    return out


def matvec_c(M, v):
    """``M v`` for component-first matrices (3, 3, ...) and vectors (3, ...), broadcast
    over the trailing axes (einsum: 1.5-2x the speed of the written-out products)."""
    return np.einsum('ik...,k...->i...', M, v)


def matmul_c(A, B):
    """``A B`` for component-first 3x3 matrices (3, 3, N) (einsum: no (N, 3, 3) copies)."""
    return np.einsum('ikn,kjn->ijn', A, B)


def inverse3_c(A, unit_columns=False):
    """``A^-1`` (3, 3, N) of component-first 3x3 matrices by their adjugate (rows
    ``a_j x a_k`` of the columns), with the Hadamard ratio ``|det A| / prod |a_j|`` (1 for
    orthogonal columns, 0 for singular ones; ``|det A|`` for columns known to be unit)."""
    adj = cross_c(A[:, [1, 2, 0]], A[:, [2, 0, 1]])     # adj[c, j] = (a_{j+1} x a_{j+2})[c]
    det = dot_c(A[:, 0], adj[:, 0])
    with np.errstate(divide='ignore', invalid='ignore'):
        inverse = adj.transpose(1, 0, 2) / det
        ratio = np.abs(det)
        if not unit_columns:
            squares = (A * A.conj()).real if np.iscomplexobj(A) else A * A
            ratio /= np.sqrt(squares.sum(axis=0).prod(axis=0))
    return inverse, ratio


def skew_c(v):
    """Cross-product matrices ``[v]x`` (3, 3, ...) of component-first vectors ``v`` (3, ...)."""
    out = np.zeros((3,) + v.shape, v.dtype)
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        out[i, j], out[j, i] = -v[k], v[k]
    return out


def acceleration_map_c(omega, alpha, out=None):
    """``[alpha]x + [omega]x^2 = omega omega^T - |omega|^2 E + [alpha]x`` (3, 3, ...) of
    component-first ``omega``, ``alpha`` (3, ...), into ``out`` if given: it maps the arm of
    a point fixed to a rotating body to the point's acceleration relative to the arm's
    origin."""
    out = np.multiply(omega[:, None], omega[None], out=out)
    square = dot_c(omega, omega)
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        out[i, i] -= square
        out[i, j] -= alpha[k]
        out[j, i] += alpha[k]
    return out


def lift(arms):
    """``G_i = [I, -[s_i]x]`` (..., 3, 6): a point's displacement at arm ``s_i`` from the
    displacement and rotation ``dX`` of the body that carries it."""
    eye = np.broadcast_to(np.eye(3), arms.shape[:-1] + (3, 3))
    return np.concatenate([eye, -skew(arms)], axis=-1)


def is_axisymmetric(inertia):
    """A body-frame inertia ``diag(a, a, c)``: axisymmetric about the body's z axis."""
    return np.array_equal(inertia, np.diag([inertia[0, 0], inertia[0, 0], inertia[2, 2]]))


def rotated_inertia_c(inertia, Rc, w, axisymmetric):
    """``R I R^T`` (3, 3, N), the fixed-frame inertia of a body-frame inertia ``I`` for
    component-first rotations ``Rc`` (3, 3, N); for ``I = diag(a, a, c)`` (``axisymmetric``
    about the body's z axis, ``w`` (3, N) in the fixed frame) ``a E + (c - a) w w^T``, no
    product."""
    if axisymmetric:
        a, c = inertia[0, 0], inertia[2, 2]
        out = (c - a) * (w[:, None] * w[None])
        out[[0, 1, 2], [0, 1, 2]] += a
        return out
    return np.einsum('aln,bln->abn', np.matmul(inertia.T, Rc), Rc)
