"""The one exception family of ``lap_planner``."""


class LapPlannerError(Exception):
    """Base of every error the planner raises on purpose."""


class ConfigError(LapPlannerError, ValueError):
    """A robot configuration, contour or request field is invalid.

    The message always starts with the field's name, e.g.
    ``platform.inertia: must be symmetric positive definite``.
    """

    def __init__(self, field, problem):
        self.field = field
        self.problem = problem
        super().__init__(f'{field}: {problem}')


class KinematicsError(LapPlannerError):
    """A pose cannot be reached (no real inverse kinematics) or is singular."""


class PlanningError(LapPlannerError):
    """The optimizer could not produce a plan that passes verification."""
