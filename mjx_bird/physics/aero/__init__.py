"""The aerodynamic models of the physics core.

``paper``: the paper's quasi-steady flat-plate model, Eqs. (6)-(12), with its independent NumPy
reference ``paper_numpy``. Imports only the physics core below it.
"""
