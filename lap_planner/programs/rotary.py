r"""Reference kinematics of 5-axis machines: the tool axis a program's rotary words mean.

A 5-axis G-code program is posted for one machine; its ``A``/``B``/``C`` words are that
machine's joint angles (degrees). With tool-centre-point programming (LinuxCNC's ``*-trt``
kinematics, Heidenhain's M128, Fanuc's G43.4) ``X Y Z`` are the tool tip in the workpiece
frame, so the rotary words only decide the tool axis there. The conventions follow
LinuxCNC's ``trtfuncs.c`` and ``5axiskins.c`` (right-hand rule about the machine axes, angles
in degrees); the pivot and offset lengths of those modules do not enter the tool-tip
position under tool-centre-point programming, so they are not needed here.

``xyzac-trt`` (table tilting about X by A, rotary table about Z by C on top of it): a point
``p`` of the workpiece is at ``M p`` in the machine frame with ``M = Rx(A) Rz(C)``; the
spindle is fixed along machine ``+Z``, so the tool axis (tip -> spindle) in the workpiece
frame is ``a = M^T e_z``:

.. math::  a = (\sin A \sin C,\; \sin A \cos C,\; \cos A)

``xyzbc-trt`` (table tilting about Y by B, rotary table about Z by C): ``M = Ry(B) Rz(C)``,

.. math::  a = (-\sin B \cos C,\; \sin B \sin C,\; \cos B)

``xyzbc-head`` (spindle head tilting about Y by B and swivelling about Z by C, table fixed;
LinuxCNC's ``5axiskins``): the tool points from the pivot to the tip along
``(sin B cos C, sin B sin C, -cos B)``, so

.. math::  a = (-\sin B \cos C,\; -\sin B \sin C,\; \cos B)

``xyz``: a 3-axis machine, ``a = +Z``; rotary words are refused.
"""
import math

import numpy as np

from ..errors import ConfigError

#: kinematics name -> the rotary words it accepts
ROTARY_WORDS = {'xyz': '', 'xyzac-trt': 'AC', 'xyzbc-trt': 'BC', 'xyzbc-head': 'BC'}
KINEMATICS = tuple(ROTARY_WORDS)


def check_kinematics(name, field='kinematics'):
    """The validated kinematics name."""
    if name is None:
        return 'xyz'
    if not isinstance(name, str) or name.lower() not in ROTARY_WORDS:
        raise ConfigError(field, f'must be one of {", ".join(KINEMATICS)}, got {name!r}')
    return name.lower()


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    one, zero = np.ones_like(t), np.zeros_like(t)
    return np.stack([np.stack([one, zero, zero], -1), np.stack([zero, c, -s], -1),
                     np.stack([zero, s, c], -1)], -2)


def _ry(t):
    c, s = np.cos(t), np.sin(t)
    one, zero = np.ones_like(t), np.zeros_like(t)
    return np.stack([np.stack([c, zero, s], -1), np.stack([zero, one, zero], -1),
                     np.stack([-s, zero, c], -1)], -2)


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    one, zero = np.ones_like(t), np.zeros_like(t)
    return np.stack([np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1),
                     np.stack([zero, zero, one], -1)], -2)


def table_rotation(kinematics, angles_deg):
    """``M`` (..., 3, 3): workpiece frame -> machine frame for joint angles ``[A, B, C]``
    (..., 3) in degrees (the identity for ``xyz`` and the head, whose table does not turn)."""
    kinematics = check_kinematics(kinematics)
    ang = np.radians(np.asarray(angles_deg, dtype=float))
    a, b, c = ang[..., 0], ang[..., 1], ang[..., 2]
    if kinematics == 'xyzac-trt':
        return _rx(a) @ _rz(c)
    if kinematics == 'xyzbc-trt':
        return _ry(b) @ _rz(c)
    return np.broadcast_to(np.eye(3), ang.shape[:-1] + (3, 3)).copy()


def tool_axis(kinematics, angles_deg):
    """Unit tool axis (tip -> spindle) in the workpiece frame (..., 3) for joint angles
    ``[A, B, C]`` (..., 3) in degrees (see the module for the conventions)."""
    kinematics = check_kinematics(kinematics)
    ang = np.radians(np.asarray(angles_deg, dtype=float))
    if ang.ndim == 1:
        return np.array(_axis_one(kinematics, *ang.tolist()))
    a, b, c = ang[..., 0], ang[..., 1], ang[..., 2]
    if kinematics == 'xyzac-trt':
        return np.stack([np.sin(a) * np.sin(c), np.sin(a) * np.cos(c), np.cos(a)], -1)
    if kinematics == 'xyzbc-trt':
        return np.stack([-np.sin(b) * np.cos(c), np.sin(b) * np.sin(c), np.cos(b)], -1)
    if kinematics == 'xyzbc-head':
        return np.stack([-np.sin(b) * np.cos(c), -np.sin(b) * np.sin(c), np.cos(b)], -1)
    return np.broadcast_to([0.0, 0.0, 1.0], ang.shape[:-1] + (3,)).copy()


def _axis_one(kinematics, a, b, c):
    """:func:`tool_axis` of one set of angles (radians), without array overhead."""
    if kinematics == 'xyzac-trt':
        return math.sin(a) * math.sin(c), math.sin(a) * math.cos(c), math.cos(a)
    if kinematics == 'xyzbc-trt':
        return -math.sin(b) * math.cos(c), math.sin(b) * math.sin(c), math.cos(b)
    if kinematics == 'xyzbc-head':
        return -math.sin(b) * math.cos(c), -math.sin(b) * math.sin(c), math.cos(b)
    return 0.0, 0.0, 1.0
