"""Limits decided at many poses from exact values at a few: consecutive poses in blocks, one
exactly evaluated anchor per block, and a bound on how far the block's poses are from it
(:func:`bounded`); :func:`spread` bounds a block's distance from its anchor per component
without per-pose work. :mod:`.kinematic_limits` uses them for the link distances and the
singularity margin."""
import numpy as np

def spread(x, starts, size, anchors):
    """(blocks, ...) per block and component, the largest ``|x[p] - x[anchor]|`` over the
    block's positions ``p`` (``size`` from each of ``starts``, up to ``len(x)``): its norm
    bounds every pose's distance from its anchor. Blocks tiling all of ``x`` are reduced in
    the array's own layout, without a copy: grid first as a reshaped view (the shorter last
    block on its own), grid last (component-first) row by row; other blocks are gathered."""
    k = len(x)
    shape = x.shape[1:]
    c = int(np.prod(shape, dtype=int))
    a = x[anchors].reshape(len(anchors), c)
    tiling = len(starts) == -(-k // size) and np.array_equal(starts, np.arange(0, k, size))
    if not tiling:      # some blocks: a block's positions, the last one repeated past k
        pos = np.minimum(starts[:, None] + np.arange(size), k - 1)
        part = x[pos].reshape(len(starts), size, c)
        hi, lo = part.max(axis=1), part.min(axis=1)
    else:
        full = k // size
        order = grid_last_order(x)
        if order is not None:       # component-first: each component's row, block by block
            g = np.moveaxis(x, 0, -1).transpose(order + (len(shape),)).reshape(c, k)
            hi = np.maximum.reduceat(g, starts, axis=1).T
            lo = np.minimum.reduceat(g, starts, axis=1).T
            if order != tuple(range(len(shape))):    # the components back in x's order
                back = (0,) + tuple(1 + int(i) for i in np.argsort(order))
                permuted = (-1,) + tuple(shape[i] for i in order)
                hi, lo = (v.reshape(permuted).transpose(back).reshape(len(v), c)
                          for v in (hi, lo))
        else:                       # grid first: (blocks, size, c) views
            g = x.reshape(k, c)
            whole = g[:full * size].reshape(full, size, c)
            hi, lo = whole.max(axis=1, initial=-np.inf), whole.min(axis=1, initial=np.inf)
            if full < len(starts):
                tail = g[full * size:]
                hi = np.concatenate([hi, tail.max(axis=0, keepdims=True)])
                lo = np.concatenate([lo, tail.min(axis=0, keepdims=True)])
    return np.maximum(hi - a, a - lo).reshape((len(starts),) + shape)


def grid_last_order(x):
    """The order of ``x``'s component axes (after the grid, axis 0) in which its memory is
    ``(components..., grid)`` C-contiguous (the component-first model's layout), or None."""
    comp = x.strides[1:]
    order = tuple(int(i) for i in np.argsort([-abs(st) for st in comp], kind='stable'))
    view = np.moveaxis(x, 0, -1).transpose(order + (x.ndim - 1,))
    return order if view.flags.c_contiguous else None


# blocks the bound did not decide are split in SPLIT and tried again, down to FINE poses
SPLIT, FINE = 4, 8


def bounded(k, step, exact_at, moved, pose_moved, sure, exact):
    """One limit's verdict at ``k`` poses in order from exact values at a few of them:
    blocks of ``step`` consecutive poses, each decided at once where its bound is conclusive;
    the blocks it does not decide split in :data:`SPLIT` (new anchors) and tried again, down
    to :data:`FINE` poses (blocks that small are not tried as a whole); then pose by pose;
    exact where no bound decides. Callbacks:

    - ``exact_at(anchors)``: the exact values (blocks, ...) at those positions;
    - ``moved(starts, size, anchors)``: how far each block's poses may be from its anchor;
    - ``pose_moved(positions, anchors)``: how far each pose is from its block's anchor;
    - ``sure(values, moved)``: where the limit surely holds; ``exact(positions)``: the
      limit evaluated exactly (bool).
    """
    ok = np.zeros(k, dtype=bool)
    size = step
    starts = np.arange(0, k, size)
    while True:
        ends = np.minimum(starts + size, k)
        anchors = (starts + ends - 1) // 2
        values = exact_at(anchors)
        if size <= FINE:        # small blocks (the band scan's): straight to pose by pose
            break
        good = sure(values, moved(starts, size, anchors))
        if good.any():
            ok[np.minimum(starts[good, None] + np.arange(size), ends[good, None] - 1)] = True
        bad = ~good
        if not bad.any():
            return ok
        starts, ends = starts[bad], ends[bad]
        size = max(FINE, -(-size // SPLIT))
        starts = (starts[:, None] + np.arange(0, step, size)[None, :]).ravel()
        starts = starts[starts < np.repeat(ends, -(-step // size))]
        step = size
    # pose by pose in the blocks left, against the block's anchor
    offsets = np.arange(size)
    positions = starts[:, None] + offsets
    inside = positions < ends[:, None]
    block = np.broadcast_to(np.arange(len(starts))[:, None], inside.shape)[inside]
    positions = positions[inside]
    todo = sure(values[block], pose_moved(positions, anchors[block]))
    ok[positions[todo]] = True
    positions = positions[~todo]
    if len(positions):
        ok[positions] = exact(positions)
    return ok
