"""Floor 3, pictures: plots (``plots``, matplotlib) and renders (``render``, MuJoCo's renderer).

May import ``io``, the physics core and the runtime; imported by ``runs``, ``studies`` and ``cli``.
"""
