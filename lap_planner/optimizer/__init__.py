"""The optimizer: MAP iterations (map), the LP/QP formulations (formulations), their solver
back-ends (solverwrapper), the time discretisation (discretisation), diagnosis (explain)."""
from .map import PlanCancelled, PlanResult, plan  # noqa: F401
from .options import PlanOptions  # noqa: F401
