"""Floor 3, input and output: flight records (``record``), run metadata (``runinfo``), output folders
(``runfolder``) and atomic writers of JSON, CSV and NumPy files (``writers``).

May import the physics core and the runtime; imported by ``viz``, ``runs``, ``studies``, ``bench``
and ``cli``.
"""
