"""Tasks x = f(q) with their Jacobians, and the stacks that order them by priority.

``planar``: the planar arm's tasks (tip position, one tip coordinate, link angle).  ``spatial``:
tasks on any link of a serial arm (pose, position, orientation, one position axis, posture).
Both stacks give the control law the same thing: ``dims``, ``labels`` and
``jacobians(q)``.
"""
