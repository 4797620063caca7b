"""Timing shared by the bench scripts: the best time of callables run in turn in one
process (a load change on this noisy VM then hits all of them alike)."""
import functools
import time


def interleaved(fns, repeats, clock=time.perf_counter, warmup=0):
    """Best time (s, by ``clock``) of each of ``fns``, called in turn ``repeats`` times after
    ``warmup`` untimed rounds (the allocator and the caches warm up)."""
    for _ in range(warmup):
        for fn in fns:
            fn()
    best = [float('inf')] * len(fns)
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            start = clock()
            fn()
            best[k] = min(best[k], clock() - start)
    return best


def best(fn, repeats, clock=time.perf_counter):
    """Best time (s) of ``fn`` over ``repeats`` calls."""
    return interleaved([fn], repeats, clock)[0]


def accumulating(fn, add):
    """``fn``, wrapped to hand the wall time (s) of each call to ``add`` (counters of the
    time a plan spends in one of its functions)."""
    @functools.wraps(fn)
    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            add(time.perf_counter() - start)
    return timed
