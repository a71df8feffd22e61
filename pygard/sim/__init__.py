"""Simulation: the firmware on the emulated hardware and what runs on it.

``hil`` (the emulated device: the firmware's host port ticked by the rig),
``scenario`` (a scenario file built and run on any device), ``experiments``
(the paper's shapes and accuracy runs on the core's plant), ``guarantees``
(the wall's guarantees measured on generated maps and patients), ``report``
(``gard report``: every scenario on every plant) and ``demo``.
"""
