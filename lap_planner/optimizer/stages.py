"""The stages of a plan, each described once: what its LP/QP optimises, over which
variables, in which sense, and when its MAP loop stops.

========================  =========  ===========  ===================================  =====
stage                     sense      force        objective (Eq.)                      solver
========================  =========  ===========  ===================================  =====
``p1``                    maximise   per point    mean cutting force (38-40)           LP
``p2_force``              maximise   constant     the constant force (direct P2)       LP
``p2_distribution``       minimise   fixed        mean sum g^2 + jerk term (45-46)     QP
``margin``                maximise   fixed        smallest normalised margin s         LP
``phase1``                minimise   fixed        mean excess max(|g| - 1, 0)          LP
========================  =========  ===========  ===================================  =====

``g`` is the normalised actuator force of Eq. 26 (:mod:`..constraints.actuator_forces`).
The merit a stage's loop maximises is its objective with the sign of ``sense``, minus a
penalty on exact force-bound violations where ``penalised``.
"""
from dataclasses import dataclass

# Converged when the LP/QP predicts less relative gain than FLAT: the objectives are flat in
# phi_ddot (A4 is small), so max |delta phi_ddot| alone may never fall below the tolerance.
FLAT = 1e-4
# the same for P2's force distribution, a secondary objective: going on to 1e-4 cost 7 more
# QPs (Stewart, m = 200) for 0.1 % lower RMS actuator load (measured)
FLAT_QP = 3e-4

PER_POINT, CONSTANT, FIXED = 'per point', 'constant', 'fixed'


@dataclass(frozen=True)
class Stage:
    """One kind of LP/QP and its MAP loop."""

    name: str              # in the iteration log and the problem pool's key
    maximise: bool         # the objective's sense
    force: str             # PER_POINT / CONSTANT: the LP/QP chooses f; FIXED: f is given
    objective: str         # 'mean_force' | 'constant_force' | 'distribution' | 'margin'
    #                        | 'excess' (built in formulations, evaluated in evaluation)
    quadratic: bool        # a QP (PlanOptions.qp_solver), else an LP (lp_backend)
    flat: float            # stop when the predicted relative gain is below this
    penalised: bool        # the merit subtracts a penalty on exact bound violations
    step_penalty: bool     # the LP prices its step (default method)
    force_rate: bool       # PlanOptions.force_rate bounds d tau / dt here

    @property
    def chooses_force(self):
        return self.force != FIXED


P1 = Stage('p1', True, PER_POINT, 'mean_force', False, FLAT, True, True, False)
P2_FORCE = Stage('p2_force', True, CONSTANT, 'constant_force', False, FLAT, True, True, False)
P2_DISTRIBUTION = Stage('p2_distribution', False, FIXED, 'distribution', True, FLAT_QP, True,
                        False, True)
MARGIN = Stage('margin', True, FIXED, 'margin', False, FLAT, False, True, True)
PHASE1 = Stage('phase1', False, FIXED, 'excess', False, FLAT, False, True, False)

STAGES = {stage.name: stage for stage in (P1, P2_FORCE, P2_DISTRIBUTION, MARGIN, PHASE1)}
