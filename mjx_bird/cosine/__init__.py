"""The cosine wingbeat and its closed loop: ``generator`` (Eqs. 2-5), ``gaits`` (the continuous
and vortex-ring parameter sets of Eqs. 2-5 and the one-wingbeat blend between them),
``guidance`` (altitude, heading and bank through the 15 joint targets; the gait by speed) and
``follower`` (a way-point path as the guidance's reference).

Floor 2 (controllers): imports the physics core only; imported by ``ga``, ``grad`` and the
floors above. Pure JAX functions, no I/O.
"""
