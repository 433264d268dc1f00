"""Floor 3, pictures: plots (matplotlib) and renders (MuJoCo's renderer).

- ``figures``: what every figure shares (the Agg figure and its save, a record argument, the
  attitude angles of a record, the wingbeat-angle axis);
- ``plots``: the figures of a flight (paths, time series, joints over a wingbeat, coefficients,
  per-surface forces);
- ``ga_plots``: the figures of the GA and the optimisers (fitness per degree, error against
  evaluations, a run beside its reference, the comparison of settings);
- ``wingbeats``: the wingbeats of a record and their steps at given angles (NumPy only);
- ``scene``: a record's model dressed for drawing, its decorations (tail fan, paths), the
  offscreen painter and one picture (``frame``);
- ``render``: contact sheets (Figs. 12-14), time sheets and videos drawn from the scene.

May import ``io``, the physics core and the runtime; imported by ``runs``, ``studies`` and ``cli``.
"""
