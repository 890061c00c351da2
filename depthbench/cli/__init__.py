"""The ``depthbench`` command line: one small module per command, dispatched by :mod:`.main`."""
