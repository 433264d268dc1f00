"""The cosine wingbeat and its closed loop: ``generator`` (Eqs. 2-5), ``guidance`` (altitude,
heading and bank through the 15 joint targets) and ``follower`` (a way-point path as the
guidance's reference).

Floor 2 (controllers): imports the physics core only; imported by ``ga``, ``grad`` and the
floors above. Pure JAX functions, no I/O.
"""
