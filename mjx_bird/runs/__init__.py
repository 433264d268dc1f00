"""Floor 3, runs: a flight, a tracked path, a landing, a GA run, as a user starts them, with their
metrics and the files they write (through ``mjx_bird.io``) and plots (``mjx_bird.viz``).

``flight`` (release from the perch, fly, write), ``tracking`` (a path flown, its report),
``metrics`` (a flown path's figures), ``landing`` (the landing flight, one or a population),
``touchdown`` (what a landing record says: the touchdown's figures, its C replay, the table),
``ga_runs`` (a GA run's problem, files and summary), ``ga_comparison`` (the comparison of
several runs).

May import the physics core, the runtime, the controllers and optimisers (``cosine``, ``ga``,
``grad``), ``presets``, ``io`` and ``viz``; imported by ``studies``, ``bench`` and ``cli``.
"""
