"""A part program as a contour: :class:`ProgramContour` (a machine-frame toolpath executed
under the time law) and :func:`load_program` (a program or job file to a contour)."""
from pathlib import Path

import numpy as np

from ..contours import Contour, MotionSamples, REFERENCES, cutting_direction
from ..errors import ConfigError
from ..geometry import dot
from .timelaw import TimeLaw, TimeLawSettings

PROGRAM_SUFFIXES = ('.apt', '.cls', '.ngc', '.nc', '.gcode', '.tap')
JOB_SUFFIXES = ('.yaml', '.yml')


class ProgramContour(Contour):
    """The motion a CNC executes for a machine-frame :class:`~.toolpath.Toolpath`.

    ``P = tip - tool_length * w`` (``reference='tool_tip'``, the program's points are tool
    tips) or the points themselves (``'platform'``); ``R0`` is the rotation-minimising frame
    of ``w`` along the path, so ``omega0 = w x w_dot`` exactly; ``u_t`` is the tool-tip path
    tangent against the feed, normal to ``w``. ``cutting_mask(t)`` is False on rapids and
    where the spindle is off; ``force`` (N, optional) is the given cutting force on cutting
    moves (0 elsewhere), for the margin problem.
    """

    def __init__(self, toolpath, settings=None, reference='tool_tip', force=None):
        if reference not in REFERENCES:
            raise ConfigError('contour.reference', f'must be one of {", ".join(REFERENCES)}, '
                              f'got {reference!r}')
        self.reference = reference
        self.toolpath = toolpath
        self.time_law = TimeLaw(toolpath, settings)
        self.settings = self.time_law.settings
        self.duration = self.time_law.duration
        self.source = toolpath.source
        if force is not None:
            force = float(force)
            if not (np.isfinite(force) and force >= 0):
                raise ConfigError('contour.force', 'must be a non-negative number')
            self.force_profile = lambda t: force * self.cutting_mask(t)
        self.force = force

    def sample(self, t, tool_length):
        """The contour interface (:class:`~lap_planner.contours.MotionSamples`), vectorised."""
        m = self.time_law.evaluate(t)
        w, wd, wdd = m['w'], m['w_dot'], m['w_ddot']
        if self.reference == 'tool_tip':
            P, Pd, Pdd = (m['tip'] - tool_length * w, m['tip_dot'] - tool_length * wd,
                          m['tip_ddot'] - tool_length * wdd)
        else:
            P, Pd, Pdd = m['tip'], m['tip_dot'], m['tip_ddot']
        u = m['u']
        # u_t: the path tangent normal to w; where the tip moves along the axis (a plunge)
        # or not at all, -u of the reference frame (no cutting direction exists there)
        tangent = m['tangent'] - dot(m['tangent'], w)[:, None] * w
        flat = np.linalg.norm(tangent, axis=1) < 1e-9
        tangent[flat] = u[flat]
        R0 = np.stack([u, np.cross(w, u), w], axis=-1)
        return MotionSamples(t=m['t'], P=P, P_dot=Pd, P_ddot=Pdd, R0=R0,
                             omega0=np.cross(w, wd), alpha0=np.cross(w, wdd),
                             u_t=cutting_direction(tangent, w))

    def cutting_mask(self, t):
        """True where the cutting force acts: a cutting move (spindle on, not a rapid)."""
        s = self.time_law.sigma(np.atleast_1d(np.asarray(t, dtype=float)), order=0)[0]
        return self.time_law.cutting[self.time_law.move_at(s)]

    def move_at(self, t):
        """Index of the executed (kept) move at times ``t``; ``time_law.line`` gives its line."""
        s = self.time_law.sigma(np.atleast_1d(np.asarray(t, dtype=float)), order=0)[0]
        return self.time_law.move_at(s)

    def report(self, moves=True):
        """The time law's report (cycle time, deviation, feed reductions, per-move table)."""
        out = self.time_law.report(moves)
        out['source'] = self.source
        out['reference'] = self.reference
        return out

    def plan_report(self, result):
        """What a program plan adds to the plan's JSON (:mod:`.report`)."""
        from .report import program_plan_report
        return program_plan_report(self, result)


def load_program(path, reference=None, roots=None):
    """A program file (APT/CLS, G-code) or a YAML job file, as a :class:`ProgramContour`.

    A bare program gets the identity placement and :class:`TimeLawSettings` defaults; a job
    file names the program, its format, reference kinematics, placement and ``time_law:``
    settings (the readers and the job file are :mod:`.readers` / :mod:`.job`).
    """
    path = Path(path)
    try:
        from . import job as job_module
    except ImportError:
        raise ConfigError('contour', f'{path}: part-program readers are not installed in '
                          'this build') from None
    if path.suffix.lower() in JOB_SUFFIXES:
        job = job_module.load_job(path, roots=roots)
    elif path.suffix.lower() in PROGRAM_SUFFIXES:
        job = job_module.bare_job(path, roots=roots)
    else:
        raise ConfigError('contour', f'{path}: not a part program ({", ".join(PROGRAM_SUFFIXES)})'
                          ' or job file')
    return program_contour_from_job(job, reference)


def program_contour_from_job(job, reference=None):
    """A :class:`ProgramContour` from a loaded job (machine-frame toolpath and settings)."""
    toolpath = job.machine_toolpath()
    settings = TimeLawSettings.from_mapping(getattr(job, 'time_law', None))
    return ProgramContour(toolpath, settings, reference or 'tool_tip',
                          getattr(job, 'force', None))
