"""The optimizer: MAP iterations (map), the LP/QP formulations (formulations), their solver
back-ends (solverwrapper), the time discretisation (discretisation), diagnosis (explain)."""
from .boundary import Boundary  # noqa: F401
from .cancellation import PlanCancelled  # noqa: F401
from .map import PlanResult, plan  # noqa: F401
from .memory import memory_estimate  # noqa: F401
from .options import PlanOptions  # noqa: F401
