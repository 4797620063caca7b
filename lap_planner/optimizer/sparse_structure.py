"""The structure of one stage's direct LP/QP: its variables, its rows as a fixed sparsity
pattern affine in the iteration's data, and its objective's constant part.

A :class:`Structure` depends on the grid (``n``, ``h``, the scheme, the collocation points,
the cutting mask) and on the stage, never on the linearisation point: it is built once and
then only read, so a problem (:class:`.sparse_problems.SparseProblem`) refills its values
from it every iteration, and problems of one shape can share it.

Variables, in order: ``phi, phi_dot, phi_ddot`` (``n`` each), then as the stage needs them
``move`` (the step, where the LP prices it), ``f`` (force-choosing stages), ``level`` (masked
constant force), ``s`` (margin), ``excess`` (phase 1). Rows: equalities (Clarabel's zero
cone) then ``<=`` inequalities (nonnegative cone). P2's force-distribution QP has no
variables for its normalised forces ``g`` (Eq. 26): they are affine in the trajectory, so the
QP is condensed onto it (:mod:`.condensed_qp`), and its trust region bounds
``phi_ddot - ref`` directly (no ``move``); ``g_variables=True`` builds the uncondensed form
(``move``, and ``g`` last with its ``6 R`` equality rows) that it is tested against.
"""
import numpy as np
import scipy.sparse as sp

from .boundary import DEFAULT_MODES, GIVEN, RATES, ZERO
from .collocation import ACTUATORS, collocation_maps, grid_differences, subpoints, tile
from .condensed_qp import CONDENSED_SCALE, SMOOTHING, Distribution
from .discretisation import recursion_matrix
from .sparse_pattern import AffinePattern, AffineRows
from .stages import CONSTANT, PER_POINT, STAGES

KINDS = tuple(STAGES)


class Structure:
    """Variables, row pattern and objective constants of one stage's direct LP/QP (options
    as :class:`.formulations.LinearisedProblem`, ``condensed`` excepted)."""

    def __init__(self, n, h, scheme, kind, trust_region=True, force_rate=None,
                 midpoints=False, closed=False, extra=None, step_penalty=False, boundary=None,
                 masked=False, cutting=None, g_variables=False):
        if kind not in KINDS:
            raise ValueError(f'unknown problem kind {kind!r}')
        if midpoints and scheme != 'cubic':
            raise ValueError('midpoints need the cubic scheme')
        stage = self.stage = STAGES[kind]
        self.kind, self.n, self.h = kind, n, h
        self.maps = collocation_maps(n, h, midpoints, stage.force == PER_POINT, extra,
                                     cutting=cutting)
        R = self.rows = self.maps[0].shape[0]
        self._tiles = None      # the maps tiled over the actuators, while building
        self.points = points = n + len(subpoints(n, extra)[0]) if midpoints else n
        self.row_points = np.concatenate([np.arange(points), np.arange(n, points)])[:R]
        self.trust_region, self.force_rate = trust_region, force_rate
        self.modes = dict(DEFAULT_MODES if boundary is None else boundary)
        self.given = [name for name in RATES if self.modes[name] == GIVEN]
        self.closed = closed
        self.step_penalty = bool(trust_region and step_penalty)
        # the QP's normalised forces as variables (the uncondensed form), else eliminated
        self.g_variables = bool(g_variables) and stage.quadratic
        self.distribution = None
        self.scale = 1.0        # the solver's objective is scale times the stage's
        self._layout(masked)
        eq, le = AffineRows(), AffineRows()
        self._trajectory_rows(eq, scheme)
        self._trust_rows(le)
        band_first = le.count
        le.add([(0, self.maps[0][:points], None, 1.0)], data=[('upper', sp.identity(points))])
        le.add([(0, self.maps[0][:points], None, -1.0)],
               data=[('lower', -sp.identity(points))])
        band_rows = np.arange(band_first, le.count)
        self._force_choice_rows(eq, le, masked)
        first = le.count
        self._force_rows(eq, le)
        # the phi band and the force-bound rows (Eq. 26), among the inequalities: the rows
        # the solver may screen (settings.Screening)
        self.force_rows = np.concatenate([band_rows, np.arange(first, le.count)])
        if force_rate:
            self._rate_rows(le)
        self.equalities = eq.count
        self.affine = AffinePattern([eq, le], self.columns, self.data_names)
        self._tiles = None
        self._objective()

    def _layout(self, masked):
        """The variables' columns (``cols``, ``sizes``, ``columns``) and the data vectors'
        sizes (``data_names``)."""
        stage, n, R = self.stage, self.n, self.rows
        names = ['phi', 'phi_dot', 'phi_ddot']
        # the step |phi_ddot - ref| as variables (move) where an LP prices it; the condensed
        # QP, unpriced, bounds phi_ddot - ref itself (2 rows per grid point, not 4)
        self.moves = self.trust_region and (self.step_penalty or not (
            stage.quadratic and not self.g_variables))
        if self.moves:
            names.append('move')
        if stage.chooses_force:
            names.append('f')
        if stage.force == CONSTANT and masked:
            names.append('level')
        if stage.objective == 'margin':
            names.append('s')
        sizes = {name: n for name in names}
        if stage.objective == 'excess':
            names.append('excess')
            sizes['excess'] = ACTUATORS * R
        if self.g_variables:
            names.append('g')
            sizes['g'] = ACTUATORS * R
        cols, start = {}, 0
        for name in names:
            cols[name] = start
            start += sizes[name]
        self.cols, self.sizes, self.columns = cols, sizes, start
        self.data_names = dict(
            B=6 * R, C=6 * R, D=6 * R, E=6 * R, K=6 * R, Bt=6 * R, Ct=6 * R, Dt=6 * R,
            Kt=6 * R, lower=self.points, upper=self.points, phi0=1, phi_end=1, ref=n, rho=1,
            cutting=n, idle=n, **{name: 1 for name in RATES})

    def _unit(self, j):
        return sp.csr_matrix(([1.0], [j % self.n], [0, 1]), shape=(1, self.n))

    def _trajectory_rows(self, eq, scheme):
        """The trajectory (Eq. 28-31 / the cubic scheme) and its boundary conditions."""
        cols, one = self.cols, sp.csr_matrix(np.ones((1, 1)))
        eq.add([(cols['phi'], recursion_matrix(self.n, self.h, scheme), None, 1.0)])
        eq.add([(cols['phi'], self._unit(0), None, 1.0)], data=[('phi0', one)])
        for name, var, j in (('phi_ddot_end', 'phi_ddot', -1), ('phi_dot0', 'phi_dot', 0),
                             ('phi_dot_end', 'phi_dot', -1), ('phi_ddot0', 'phi_ddot', 0)):
            if self.modes[name] == ZERO:
                eq.add([(cols[var], self._unit(j), None, 1.0)])
            elif self.modes[name] == GIVEN:
                eq.add([(cols[var], self._unit(j), None, 1.0)], data=[(name, one)])
        if self.closed:
            eq.add([(cols['phi'], self._unit(-1), None, 1.0)], data=[('phi_end', one)])

    def _trust_rows(self, le):
        """The trust region on ``phi_ddot - ref``: through ``move`` or directly."""
        cols, n = self.cols, self.n
        eye_n, every = sp.identity(n, format='csr'), sp.csr_matrix(np.ones((n, 1)))
        if self.moves:
            for sign in (1.0, -1.0):     # |phi_ddot - ref| <= move
                le.add([(cols['phi_ddot'], eye_n, None, sign), (cols['move'], eye_n, None, -1.0)],
                       data=[('ref', sign * eye_n)])
            le.add([(cols['move'], eye_n, None, 1.0)], data=[('rho', every)])
            le.add([(cols['move'], eye_n, None, -1.0)], np.zeros(n))
        elif self.trust_region:
            for sign in (1.0, -1.0):     # |phi_ddot - ref| <= rho
                le.add([(cols['phi_ddot'], eye_n, None, sign)],
                       data=[('ref', sign * eye_n), ('rho', every)])

    def _force_choice_rows(self, eq, le, masked):
        """The cutting force the stage chooses: nonnegative, constant (over the cutting
        points, through ``level``, where masked), 0 where it does not cut."""
        stage, cols, n = self.stage, self.cols, self.n
        eye_n = sp.identity(n, format='csr')
        chain = sp.eye(n - 1, n, 1) - sp.eye(n - 1, n)
        if stage.chooses_force:
            le.add([(cols['f'], eye_n, None, -1.0)], np.zeros(n))
        if stage.force == CONSTANT and masked:
            le.add([(cols['level'], eye_n, None, -1.0)], np.zeros(n))
            eq.add([(cols['level'], chain, None, 1.0)])
            eq.add([(cols['f'], eye_n, None, 1.0), (cols['level'], eye_n, 'cutting', -1.0)])
        elif stage.force == CONSTANT:
            eq.add([(cols['f'], chain, None, 1.0)])
        if stage.force == PER_POINT and masked:
            eq.add([(cols['f'], eye_n, 'idle', 1.0)])

    def _g_terms(self, sign):
        """``g = B phi_ddot + C phi_dot + D phi + E f + K`` at every row (Eq. 32 in Eq. 26),
        ``K`` apart: the terms of :meth:`.AffineRows.add`."""
        Mp, Mv, Ma, Mf = self._tiled()
        terms = [(0, Ma, 'B', sign), (0, Mv, 'C', sign), (0, Mp, 'D', sign)]
        if self.stage.chooses_force:
            terms.append((self.cols['f'], Mf, 'E', sign))
        return terms

    def _tiled(self):
        """The collocation maps tiled over the actuators (:func:`.collocation.tile`), made
        once."""
        if self._tiles is None:
            self._tiles = tuple(tile(M) for M in self.maps)
        return self._tiles

    def _force_rows(self, eq, le):
        """The force bounds ``|g| <= 1`` (Eq. 26) as the stage's objective has them, and the
        condensed QP's objective pattern."""
        stage, cols, n, R = self.stage, self.cols, self.n, self.rows
        eye_g = sp.identity(6 * R, format='csr')
        g_terms = self._g_terms
        if self.g_variables:
            eq.add([(cols['g'], eye_g, None, 1.0)] + g_terms(-1.0), data=[('K', eye_g)])
            le.add([(cols['g'], eye_g, None, 1.0)], 1.0)
            le.add([(cols['g'], eye_g, None, -1.0)], 1.0)
        elif stage.objective == 'margin':
            eq.add([(cols['s'], sp.eye(n - 1, n, 1) - sp.eye(n - 1, n), None, 1.0)])
            s_r = 2.0 * self._tiled()[3]
            le.add(g_terms(1.0) + [(cols['s'], s_r, None, 1.0)], 1.0, [('K', -eye_g)])
            le.add(g_terms(-1.0) + [(cols['s'], s_r, None, 1.0)], 1.0, [('K', eye_g)])
        elif stage.objective == 'excess':
            le.add(g_terms(1.0) + [(cols['excess'], eye_g, None, -1.0)], 1.0, [('K', -eye_g)])
            le.add(g_terms(-1.0) + [(cols['excess'], eye_g, None, -1.0)], 1.0, [('K', eye_g)])
            le.add([(cols['excess'], eye_g, None, -1.0)], np.zeros(6 * R))
        else:       # |g| <= 1: the LPs' rows, and the condensed QP's
            le.add(g_terms(1.0), 1.0, [('K', -eye_g)])
            le.add(g_terms(-1.0), 1.0, [('K', eye_g)])
        if stage.quadratic and not self.g_variables:
            forces = AffineRows()
            forces.add(g_terms(1.0))
            self.distribution = Distribution(AffinePattern([forces], 3 * n, self.data_names),
                                             self.columns, cols['phi_ddot'], n, self.h, R)
            self.scale = CONDENSED_SCALE

    def _rate_rows(self, le):
        """The bound on the actuator forces' rate between grid points."""
        Mp, Mv, Ma, _ = self._tiled()
        G = grid_differences(self.n, self.rows)
        rate = [(0, (G, Ma), 'Bt', 1.0), (0, (G, Mv), 'Ct', 1.0), (0, (G, Mp), 'Dt', 1.0)]
        le.add(rate, self.force_rate * self.h, [('Kt', -G)])
        le.add([(c, M, name, -1.0) for c, M, name, _ in rate], self.force_rate * self.h,
               [('Kt', G)])

    def _objective(self):
        """``min 1/2 x'Px + q'x (+ w q_move'x)``; ``sign`` -1 for maximised stages."""
        stage, cols, n, R, h = self.stage, self.cols, self.n, self.rows, self.h
        q = np.zeros(self.columns)
        self.sign = -1.0 if stage.maximise else 1.0
        P = sp.csc_matrix((self.columns, self.columns))
        self.P_full = P       # symmetric, for the objective's value (the solvers take triu)
        if stage.objective == 'margin':
            q[cols['s']] = -1.0
        elif stage.objective == 'excess':
            q[cols['excess']:cols['excess'] + 6 * R] = 1.0 / R
        elif stage.objective == 'distribution' and self.distribution is not None:
            P = self.distribution.P0       # its values come with the data (set)
        elif stage.objective == 'distribution':
            g0, a0 = cols['g'], cols['phi_ddot']
            jerk = (sp.eye(n - 1, n, 1) - sp.eye(n - 1, n)) / h
            diag = sp.coo_matrix(sp.identity(6 * R) * (2.0 / R))
            smooth = sp.coo_matrix(jerk.T @ jerk * (2.0 * SMOOTHING * h))
            P = sp.coo_matrix((np.concatenate([diag.data, smooth.data]),
                               (np.concatenate([diag.row + g0, smooth.row + a0]),
                                np.concatenate([diag.col + g0, smooth.col + a0]))),
                              shape=(self.columns, self.columns))
            self.P_full = P.tocsr()
            P = sp.triu(P).tocsc()
        elif stage.force == PER_POINT:
            q[cols['f']:cols['f'] + n] = -1.0 / n
        else:
            q[cols['level'] if 'level' in cols else cols['f']] = -1.0
        self.q, self.P = q, P
        self.q_move = np.zeros(self.columns)
        if self.step_penalty:
            self.q_move[cols['move']:cols['move'] + n] = 1.0 / n
