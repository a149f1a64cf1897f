"""The ``constraint.*`` parameters of the constrained-arm nodes, and the model they build.

``constrained_arm_simulator`` and ``hybrid_force_controller`` read one table, so one params
file serves both: ``constraint.type`` (``plane`` | ``line``), ``constraint.link`` (empty: the
chain's tip_link), ``constraint.point`` [m], ``constraint.normal`` (plane) or
``constraint.direction`` (line), and ``gravity`` [m/s^2].  Every vector is in base_link axes.
"""

import numpy as np

from robotics2_ros.core.constrained.constraints import (
    CONSTRAINT_KINDS, Constraint, make_constraint)
from robotics2_ros.core.constrained.models import SerialArmModel, STANDARD_GRAVITY
from robotics2_ros.ros.parameters import ConfigurationError, ParameterSpec
from robotics2_ros.ros.urdf_model import UrdfChain


def constraint_specs() -> list:
    """Return the ``constraint.*`` parameters and ``gravity``."""
    return [
        ParameterSpec('constraint.type', 'plane',
                      'plane (1 row: constraint.normal) or line (2 rows: '
                      'constraint.direction) holding the link origin',
                      choices=tuple(CONSTRAINT_KINDS), read_only=True),
        ParameterSpec('constraint.link', '',
                      'the link whose origin is held; empty: tip_link', read_only=True),
        ParameterSpec('constraint.point', [0.0, 0.0, 0.0],
                      'a point of the plane or line, base_link axes', unit='m', length=3,
                      read_only=True),
        ParameterSpec('constraint.normal', [0.0, 0.0, 1.0],
                      'plane: its normal (any length > 0), base_link axes; lambda > 0 pushes '
                      'the link along it', length=3, read_only=True),
        ParameterSpec('constraint.direction', [1.0, 0.0, 0.0],
                      'line: its direction (any length > 0), base_link axes', length=3,
                      read_only=True),
        ParameterSpec('gravity', list(STANDARD_GRAVITY),
                      'gravity in base_link axes (the URDF inertias weigh under it)',
                      unit='m/s^2', length=3, read_only=True),
    ]


def constraint_link(chain: UrdfChain, values: dict) -> str:
    """Return the constrained link: ``constraint.link``, or the chain's tip_link."""
    link = values['constraint.link'] or chain.tip_link
    if link not in chain.links:
        raise ConfigurationError(f'constraint.link {link!r} is not on the chain '
                                 f'{chain.base_link} -> {chain.tip_link} ({list(chain.links)})')
    return link


def build_constraint(values: dict) -> Constraint:
    """Return the plane or line of ``values``.

    Raises:
        ConfigurationError: a normal or direction of zero length.

    """
    kind = values['constraint.type']
    point = values['constraint.point']
    vector = values['constraint.normal' if kind == 'plane' else 'constraint.direction']
    try:
        return make_constraint(kind, np.asarray(point, dtype=float), vector)
    except ValueError as err:
        name = 'constraint.normal' if kind == 'plane' else 'constraint.direction'
        raise ConfigurationError(f'{name} refused: {err}') from None


def build_model(chain: UrdfChain, values: dict) -> SerialArmModel:
    """Return the ``SerialArmModel`` of ``chain`` under the constraint of ``values``.

    Raises:
        ConfigurationError: the link is not on the chain, a vector is refused.

    """
    link = constraint_link(chain, values)
    constraint = build_constraint(values)
    try:
        return SerialArmModel(chain.arm, link, constraint, values['gravity'])
    except ValueError as err:
        raise ConfigurationError(str(err)) from None


#: The entries of ``constraint_state`` after the rows' values.
CONSTRAINT_STATE_TAIL = ('kinetic_energy', 'potential_energy', 'stamp')


def constraint_state_labels(constraint: Constraint) -> tuple:
    """Return the labels of ``constraint_state``: ``h.<row>``, ``hdot.<row>``, ``lambda.<row>``.

    Each quantity over the rows (``Constraint.row_names``), then ``CONSTRAINT_STATE_TAIL``:
    ``h.normal, hdot.normal, lambda.normal, kinetic_energy, potential_energy, stamp`` for a
    plane.
    """
    return tuple(f'{kind}.{row}' for kind in ('h', 'hdot', 'lambda')
                 for row in constraint.row_names) + CONSTRAINT_STATE_TAIL
