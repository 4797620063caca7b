"""A model summary of a robot on a contour: what the kinematics and dynamics allow."""
import numpy as np

from .constraints.actuator_forces import force_bounds, pointwise_max_force
from .constraints.phi_bounds import InfeasibleReference, check_workspace, phi_bounds
from .dynamics import actuator_forces, cutting_force_coefficient
from .errors import ConfigError


def model_summary(robot, contour, segments=200):
    """Strokes used, phi band, cond(J_p) range, and the pointwise maximum cutting force along
    the contour's reference trajectory of ``phi`` (``-theta`` for the paper's circle)."""
    cfg = robot.config
    samples = contour.grid(segments, cfg.tool_length)
    phi, phi_dot, phi_ddot = contour.reference_phi(samples.t, robot.home_rotation())
    motion = robot.motion(samples, phi, phi_dot, phi_ddot)
    check_workspace(robot, samples, phi)      # ConfigError where no phi meets the limits
    try:
        bounds = phi_bounds(robot, samples, phi)
    except InfeasibleReference as exc:
        raise ConfigError('contour', f'along the reference phi the {exc.limit} limit fails at '
                          f't = {samples.t[exc.index]:.4g} s (grid point {exc.index} of '
                          f'{len(samples) - 1}); a plan starts from the nearest feasible phi '
                          'instead') from None
    tau0 = actuator_forces(robot, samples, phi, phi_dot, phi_ddot, 0.0, motion=motion)
    lower, upper = force_bounds(cfg, motion.q_dot)
    fmax = pointwise_max_force(tau0, cutting_force_coefficient(robot, samples, motion.R),
                               lower, upper)
    cond = np.linalg.cond(motion.jacobian)
    below, above = phi - bounds.lower, bounds.upper - phi
    return {
        'robot': cfg.name, 'type': cfg.type, 'segments': segments,
        'duration_s': contour.duration,
        'stroke_m': cfg.stroke.tolist(),
        'q_min_m': motion.q.min(axis=0).tolist(), 'q_max_m': motion.q.max(axis=0).tolist(),
        'phi_band_below_reference_rad': [float(below.min()), float(below.max())],
        'phi_band_above_reference_rad': [float(above.min()), float(above.max())],
        'phi_band_limits': sorted(set(bounds.lower_limit.tolist())
                                  | set(bounds.upper_limit.tolist())),
        'jacobian_condition': [float(cond.min()), float(cond.max())],
        'pointwise_max_cutting_force_N': [float(fmax.min()), float(fmax.max())],
        'pointwise_max_cutting_force_at_s': float(samples.t[np.argmin(fmax)]),
    }


def format_summary(s):
    lines = [f"{s['robot']} ({s['type']}) on a {s['duration_s']:g} s contour, "
             f"{s['segments']} segments",
             f"  strokes: {s['stroke_m'][0]:.3f} .. {s['stroke_m'][1]:.3f} m available; used "
             + ', '.join(f'{a:.3f}..{b:.3f}' for a, b in zip(s['q_min_m'], s['q_max_m'])),
             f"  phi band around the reference: -{s['phi_band_below_reference_rad'][0]:.3f} .. "
             f"+{s['phi_band_above_reference_rad'][0]:.3f} rad at its narrowest "
             f"(bound by {', '.join(s['phi_band_limits'])})",
             f"  cond(J_p): {s['jacobian_condition'][0]:.2f} .. {s['jacobian_condition'][1]:.2f}",
             f"  pointwise max cutting force along the reference: "
             f"{s['pointwise_max_cutting_force_N'][0]:.1f} .. "
             f"{s['pointwise_max_cutting_force_N'][1]:.1f} N (lowest at "
             f"t = {s['pointwise_max_cutting_force_at_s']:.2f} s)"]
    return '\n'.join(lines)


def json_safe(obj):
    """``obj`` with numpy scalars made plain and non-finite floats made ``None`` (JSON)."""
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


def _initial_line(fmax):
    """What the initial trajectory allowed: the least pointwise maximum force over the
    points that cut (``inf``: no cutting there), and how many points break an actuator bound
    already without cutting force (``-inf``)."""
    broken, cutting = np.isneginf(fmax), np.isfinite(fmax)
    text = (f"  initial trajectory allowed at least {fmax[cutting].min():.2f} N pointwise"
            if cutting.any() else "  initial trajectory: no grid point cuts")
    if broken.any():
        text += (f"; {int(broken.sum())} of {fmax.size} grid points break an actuator bound "
                 "even without cutting force")
    return text


def format_plan(result, closure=None):
    """The CLI's plain-text account of a plan (and of its energy closure)."""
    s = result.summary()
    head = (f"{s['robot']} {s['problem'].upper()} ({s['method']}, {s['segments']} segments): "
            + ('OK' if result.success else 'FAILED'))
    lines = [head, f"  iterations {s['iterations']}, converged {s['converged']}, "
                   f"{s['solve_time_s']:.2f} s"]
    if result.f is not None:
        lines.append(f"  cutting force: min {s['f_min']:.2f} N, max {s['f_max']:.2f} N"
                     + (f", constant {s['f_const']:.2f} N" if s['f_const'] is not None else '')
                     + (f", smallest margin {100 * s['margin']:.2f} % of the range"
                        if s['margin'] is not None else ''))
        if result.initial is not None:         # P3 starts from no initial trajectory
            lines.append(_initial_line(np.asarray(result.initial['f_max'])))
    if s['max_violation_N'] is not None:
        lines.append(f"  verification (nonlinear, {result.options.verify_rate:g} Hz): worst "
                     f"violation {s['max_violation_N']:.3g} N "
                     f"({100 * s['max_violation_fraction']:.3g} % of the range)")
    if s['work']:
        lines.append(f"  work: actuators {s['work']['actuators_J']:.4f} J, cutting "
                     f"{s['work']['cutting_J']:.4f} J, total {s['work']['total_J']:.2e} J")
    if closure:
        lines.append('  energy closure (grid / dense): ' + ', '.join(
            f'm={m}: {w:.2e} / {d:.2e} J' for m, w, d in closure))
    if s['error']:
        lines.append(f"  error: {s['error']}")
    return '\n'.join(lines)
