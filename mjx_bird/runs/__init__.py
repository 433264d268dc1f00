"""Floor 3, runs: a flight, a tracked path, a landing, a GA run, as a user starts them, with their
metrics and the files they write (through ``mjx_bird.io``) and plots (``mjx_bird.viz``).

May import the physics core, the runtime, the controllers and optimisers (``cosine``, ``ga``,
``grad``), ``presets``, ``io`` and ``viz``; imported by ``studies``, ``bench`` and ``cli``.
"""
