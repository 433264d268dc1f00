"""Floor 3, benchmarks: the ``mjx-bird bench`` run (``run``), C MuJoCo peers (``peers``) and the
roofline (``roofline``). May import every floor below the command line; imported only by ``cli``.
"""
