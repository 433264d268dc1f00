"""Floor 3, studies: many runs asked one question (robustness in wind, a parameter sweep, the flight
envelope and power curve, climb, Pennycuick's theory beside it) and the searches behind them.

``robustness`` (tracking in moving air), ``sweep`` (a sharded, resumable parameter sweep) and
``sweep_spec`` (its spec, cases and chunks), ``envelope`` (level flight against speed),
``power`` (where a wingbeat's work goes), ``pennycuick`` (the theory's power curve), ``climb``
(climb and glide), ``slow_flight`` (the slowest level flight of a gait family),
``landing_search`` (the landing plan over the start cases), ``flare_search`` (the flare from
branch states), ``learn`` (the evolved guidance's training by evosax), ``learn_episodes`` (its
episodes and their batched, scored flights) and ``learn_compare`` (the policy against the
cascade on the paper's paths).

May import everything below it (``runs``, ``io``, ``viz``, ``presets``, the controllers, the core);
imported only by ``bench`` and ``cli``.
"""
