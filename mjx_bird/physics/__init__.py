"""Floor 1, the physics core: pure JAX (and the NumPy references), no files, no printing.

``morphology`` (dimensions, masses, joint limits), ``constants`` (names and numbering), ``model``
(MJCF, ``Physics``, ``BirdModel``), ``aero`` (the aerodynamic models), ``wind`` (steady wind, gusts,
Dryden turbulence), ``control`` (PD joint control, Eqs. 25-27), ``dynamics`` (the tree dynamics),
``sim`` (state, step, rollout), ``contact`` (ground and perch), ``frames``, ``pytree``.
Imports only ``mjx_bird.runtime``; every floor above may import it.
"""
