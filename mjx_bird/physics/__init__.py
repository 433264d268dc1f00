"""Floor 1, the physics core: pure JAX (and the NumPy references), no files, no printing.

``morphology`` (dimensions, masses, joint limits), ``constants`` (names and numbering), ``mjcf``
(the MJCF from the morphology, ``Physics``: the environment settings), ``model`` (compilation,
``BirdModel``, servo gains, wing geometry, the Eq. (1) frequency range), ``aero`` (the aerodynamic
models), ``airfield`` (the air as a JAX field: steady wind, 1 - cosine gusts, Dryden turbulence
modes, ``velocity``), ``wind`` (its plain description, ``AirSpec``: validation, JSON), ``control``
(PD joint control, Eqs. 25-27), ``dynamics`` (the tree dynamics), ``sim`` (state, step, rollout),
``failures`` (the failure codes, the exceptions and the checks ``sim`` reads them with),
``contact`` (ground and perch), ``frames``, ``pytree``.
Imports only ``mjx_bird.runtime``; every floor above may import it.
"""
