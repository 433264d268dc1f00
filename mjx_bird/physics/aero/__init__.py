"""The aerodynamic models of the physics core (``Physics.aero`` chooses one).

``paper``: the paper's quasi-steady flat-plate model, Eqs. (6)-(12), with its independent NumPy
reference ``paper_numpy``. ``unsteady``: a finite-span, unsteady strip model (a horseshoe lattice
over the wing strips, Wagner and Kuessner circulation lag, added mass, dynamic stall, profile and
parasite drag), built from ``lattice``, ``indicial`` and ``stall``; ``planform`` lays a flat wing out
as strips; ``vehicle`` puts the strips on the vehicle's bodies and turns their forces into
``xfrc_applied``. Imports only the physics core below it.
"""
