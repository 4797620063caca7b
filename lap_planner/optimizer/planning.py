"""The one entry point of a plan, for the CLI and the node alike: :func:`plan_job` decides
whether a contour is planned in one piece (:func:`.map.plan`) or in time windows
(:func:`.windows.plan_program`), and :func:`memory_needed` says, before it runs, how much
memory that plan takes. Both follow one rule, :func:`windowed`, so the CLI and the node
plan the same request the same way."""
from ..errors import ConfigError
from .map import plan
from .memory import memory_estimate
from .options import PlanOptions
from .windows import memory_estimate_program, plan_program, wants_windows
from .time_optimal.windowed import plan_windowed as plan_p3_windowed
from .time_optimal.windowed import wants_windows as p3_windows


def windowed(contour, options):
    """Whether ``contour`` is planned in windows: longer than the windows' threshold, or a
    window length or a Dask scheduler given (:func:`.windows.wants_windows`); P3 has its
    own windows in the path parameter (:mod:`.time_optimal.windowed`)."""
    return options.problem != 'p3' and wants_windows(contour, options)


def memory_needed(contour, options):
    """Bytes the plan :func:`plan_job` would make needs at most (fitted to measured peak
    resident-set growth, :mod:`.memory`)."""
    if windowed(contour, options):
        return memory_estimate_program(contour, options)
    return memory_estimate(contour, options)


def plan_job(robot, contour, options=None, progress=None, window_progress=None, cancel=None,
             executor=None, settings=None):
    """Plan ``contour`` on ``robot``: a :class:`.results.PlanResult` (one piece) or a
    :class:`.window_types.ProgramResult` (windows; ``executor``: a ``concurrent.futures``
    executor for them, e.g. a Dask client). ``progress`` gets each iteration of a one-piece
    plan, ``window_progress`` each finished window; ``cancel()`` true ends either.
    ``settings`` (:class:`.settings.OptimizerSettings`) applies to one-piece plans; windows
    plan with the defaults, and a windowed plan given other settings is refused."""
    options = options or PlanOptions()
    if options.problem == 'p3' and p3_windows(contour, options):
        return plan_p3_windowed(robot, contour, options, window_progress, cancel, executor)
    if windowed(contour, options):
        if settings is not None:
            raise ConfigError('settings', 'a windowed plan uses the default optimizer '
                              'settings')
        return plan_program(robot, contour, options, progress=window_progress, cancel=cancel,
                            executor=executor)
    return plan(robot, contour, options, progress=progress, cancel=cancel, settings=settings)
