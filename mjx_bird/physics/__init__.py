"""The physics core's floor: pure JAX models of the vehicle's physics, no I/O.

Modules here import only from the physics core (``mjx_bird.pytree``, ``mjx_bird.constants``,
``mjx_bird.morphology``) and from each other; controllers, optimisers, runs and the command line
may import them, never the reverse.
"""
