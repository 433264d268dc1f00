"""Floor 3, input and output: flight records (``record``), run metadata (``runinfo``), output folders
(``runfolder``), atomic writers of JSON, CSV and NumPy files (``writers``) and a trained
policy's files (``policy_file``).

May import the physics core and the runtime; imported by ``viz``, ``runs``, ``studies``, ``bench``
and ``cli``.
"""
