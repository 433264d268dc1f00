"""The unsteady, finite-span strip aerodynamics ("unsteady" model), pure JAX on N strips.

- ``lattice``: horseshoe vortex lattice (Weissinger class): Biot-Savart, influence, normal-wash
  AIC and a pure-JAX linear solve (no LAPACK, reverse-mode differentiable).
- ``indicial``: Wagner and Kuessner indicial lags as exact exponential updates.
- ``stall``: Oye's one-state dynamic stall and the flat-plate post-stall normal force.
- ``unsteady``: the strip model that combines them, ``strip_forces(config, geom, state, h)``.

Independent of MuJoCo: the caller fills ``unsteady.StripGeom`` from its sites and applies the
returned forces. The quasi-steady model of the paper stays in ``mjx_bird.aero``.
"""
