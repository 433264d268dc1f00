"""Gradient-based wingbeat optimisation through MJX, its baselines, and guidance tuning.

- ``loss``: the 18-gene reparameterisation, the rollout under genes, the position loss, the
  problem (start state, cosine reference);
- ``optimize``: ``OptimizeConfig``, the optax loop ``optimize`` and its ``Result``;
- ``baselines``: the whole-wingbeat CMA-ES on the same loss, the per-degree search of
  ``mjx_bird.ga``, and ``compare`` (every method on one problem);
- ``memory``: memory of the backward pass with and without rematerialisation;
- ``guidance_tuning``: the guidance gains tuned by gradients through a closed-loop flight.

Floor 2 (controllers and optimisers): imports the physics core, ``cosine`` and ``ga``; no
printing, plotting, files or argparse. Imported by the runs-and-reports floor and ``cli``.
The library functions are pure and unjitted; the drivers (``optimize``, ``cma_es_wingbeat``,
``tune_guidance``, ``measure_memory``) compile once at their outer edge.
"""
