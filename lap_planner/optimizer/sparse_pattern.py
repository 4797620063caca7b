"""Sparse matrices of a fixed pattern whose entries are affine in named data vectors: the
building blocks of the direct LP/QPs (:mod:`.sparse_structure`). Rows are collected as
triplets once (:class:`AffineRows`); :class:`AffinePattern` turns them into one CSC pattern
and, per data vector ``X``, a sparse map ``W_X`` from ``X`` to the entries it touches, so a
loaded iteration's values are ``A.data = A0 + sum_X W_X X`` (and likewise ``b``)."""
import numpy as np
import scipy.sparse as sp


class AffineRows:
    """Rows of ``A x (=, <=) b`` whose entries are affine in named data vectors.

    ``A`` terms are triplets ``(row, col, weight, name, index)``: the entry gets
    ``weight`` (``name`` None) or ``weight * X_name[index]``; ``b`` terms are a constant plus
    ``L_name @ X_name``.
    """

    def __init__(self):
        self.count = 0
        self.a = []
        self.b0 = []
        self.b = []

    def add(self, terms, rhs=0.0, data=()):
        """Append rows: ``terms`` a list of ``(col0, M, name, sign)`` (``diag(X_name) M`` or
        ``M`` for ``name`` None, at columns ``col0 + M``'s), or ``(col0, (L, M), name, sign)``
        for ``L diag(X_name) M``; ``rhs`` a constant, ``data`` ``(name, L)`` pairs."""
        rows = None
        for col0, M, name, sign in terms:
            if isinstance(M, tuple):
                i, c, w, k = product(*M)
                rows = M[0].shape[0]
            else:
                i, c, w = triplets(M)
                k, rows = i, M.shape[0]
            self.a.append((i + self.count, c + col0, sign * w, name, k))
        for name, L in data:
            rows = L.shape[0]
        rows = rows if rows is not None else np.size(rhs)
        self.b0.append(np.broadcast_to(np.asarray(rhs, float), (rows,)))
        for name, L in data:
            i, c, w = triplets(L)
            self.b.append((name, i + self.count, c, w))
        self.count += rows


def triplets(M):
    """``(row, col, value)`` of the entries of ``M`` in its storage order (a CSR matrix's
    read off its arrays: the entries and order of ``coo_matrix(M)`` without building one)."""
    if sp.issparse(M) and M.format == 'csr':
        return np.repeat(np.arange(M.shape[0]), np.diff(M.indptr)), M.indices, M.data
    M = sp.coo_matrix(M)
    return M.row, M.col, M.data


def product(L, M):
    """Triplets of ``L diag(X) M``: ``(row, col, L_ir M_rc, r)`` for every pair of entries."""
    M = M if sp.issparse(M) and M.format == 'csr' else sp.csr_matrix(M)
    row, col, data = triplets(L)
    counts = np.diff(M.indptr)[col]
    which = np.repeat(np.arange(len(data)), counts)
    first = np.repeat(M.indptr[col] - np.cumsum(counts) + counts, counts)
    pos = first + np.arange(len(which))
    return row[which], M.indices[pos], data[which] * M.data[pos], col[which]


class AffinePattern:
    """A CSC matrix (and vector) of fixed pattern, affine in named data vectors."""

    def __init__(self, groups, columns, sizes):
        offsets = np.cumsum([0] + [g.count for g in groups])
        rows = int(offsets[-1])
        parts = [(i + off, c, w, name, k) for g, off in zip(groups, offsets)
                 for i, c, w, name, k in g.a]
        i = np.concatenate([p[0] for p in parts]).astype(np.int64)
        c = np.concatenate([p[1] for p in parts]).astype(np.int64)
        keys, inverse = np.unique(c * rows + i, return_inverse=True)
        nnz = len(keys)
        self.shape = (rows, columns)
        self.indices = (keys % rows).astype(np.int64)
        self.indptr = np.concatenate(
            [[0], np.cumsum(np.bincount(keys // rows, minlength=columns))]).astype(np.int64)
        start, self.data0, self.maps = 0, np.zeros(nnz), {}
        for row, col, w, name, k in parts:
            pos = inverse[start:start + len(row)]
            start += len(row)
            if name is None:
                self.data0 += np.bincount(pos, weights=w, minlength=nnz)
            else:
                self.maps.setdefault(name, []).append((pos, k, w))
        self.maps = {name: sp.csr_matrix((np.concatenate([w for _, _, w in t]),
                                          (np.concatenate([p for p, _, _ in t]),
                                           np.concatenate([k for _, k, _ in t]))),
                                         shape=(nnz, sizes[name]))
                     for name, t in self.maps.items()}
        self.b0 = np.concatenate([np.concatenate(g.b0) if g.b0 else np.zeros(0)
                                  for g in groups])
        bmaps = {}
        for g, off in zip(groups, offsets):
            for name, r, k, w in g.b:
                bmaps.setdefault(name, []).append((r + off, k, w))
        self.bmaps = {name: sp.csr_matrix((np.concatenate([w for _, _, w in t]),
                                           (np.concatenate([r for r, _, _ in t]),
                                            np.concatenate([k for _, k, _ in t]))),
                                          shape=(rows, sizes[name]))
                      for name, t in bmaps.items()}

    def values(self, data):
        """``(A.data, b)`` for the data vectors ``data`` (name -> array)."""
        values = self.data0.copy()
        for name, W in self.maps.items():
            values += W @ data[name]
        b = self.b0.copy()
        for name, W in self.bmaps.items():
            b += W @ data[name]
        return values, b

    def matrix(self, values):
        return sp.csc_matrix((values, self.indices, self.indptr), shape=self.shape)

