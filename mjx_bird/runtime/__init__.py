"""Floor 0, runtime: how programs run, not what they compute.

``parallel`` (one CPU device per core, splitting a population over them), ``executables`` (the
compile cache of jitted functions) and ``executable_store`` (compiled programs kept on disk),
``timeline`` (start-up milestones), ``interrupts`` (Ctrl-C at any moment: compiles and waits an
interrupt does not wait for). Imports nothing of the package; every floor above may import it.
"""
