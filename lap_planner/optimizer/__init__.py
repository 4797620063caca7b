"""The optimizer (docs/architecture.md): ``plan`` (map) runs a problem's stages (drivers,
stages) as MAP loops (iteration) on LP/QPs (formulations, pool, solverwrapper), scored
exactly (evaluation), on a plan's context (context, boundary); results (results), diagnosis
(explain), memory (memory) and cancellation (cancellation)."""
from .boundary import Boundary  # noqa: F401
from .cancellation import PlanCancelled  # noqa: F401
from .map import PlanResult, plan  # noqa: F401
from .memory import memory_estimate  # noqa: F401
from .options import PlanOptions  # noqa: F401
