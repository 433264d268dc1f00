"""The cosine wingbeat and its closed loop: ``generator`` (Eqs. 2-5), ``gaits`` (the continuous
and vortex-ring parameter sets of Eqs. 2-5 and the one-wingbeat blend between them),
``guidance`` (altitude, heading and bank through the 15 joint targets; the gait by speed) and
its ``gains``, ``frequency`` (the wingbeat frequency as a control), ``follower`` (a way-point
path as the guidance's reference), ``paths`` (the built-in and CSV way-point paths), ``landing``
(the landing guidance: glide slope, flare, touchdown), ``planner`` (the cascade adjusted
every wingbeat by a search over simulated futures) and ``policy`` (an evolved MLP, a bounded
residual on the cascade's generator parameters).

Floor 2 (controllers): imports the physics core only; imported by ``ga``, ``grad`` and the
floors above. Pure JAX functions, no I/O.
"""
