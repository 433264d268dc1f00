"""Floor 3, studies: many runs asked one question (robustness in wind, a parameter sweep, the flight
envelope and power curve, climb, Pennycuick's theory beside it) and the searches behind them.

May import everything below it (``runs``, ``io``, ``viz``, ``presets``, the controllers, the core);
imported only by ``bench`` and ``cli``.
"""
