"""Headless core of UPG Puppetry.

Nothing under ``core`` imports Qt: the GUI in ``app`` talks to it through small
objects (clips, trajectories, motions, engines) and runs long work in threads.
"""

__version__ = "0.1.0"
