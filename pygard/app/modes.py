"""The device modes as the console offers them: which parameters each uses
(with labels and units), which may change only while no mode runs, and how
much a mode assists the patient by itself.

One place for these facts: the console's forms (service.py), the plans of
exercises (plan.py) and the trials' assistance level (game.py) read them here.
"""
from __future__ import annotations

from ..device import PARAMS

# The console's form: which parameters each mode uses, with labels and units.
PARAM_FORM = {"path_speed_mm_s": ("path speed", "mm/s"), "mass_kg": ("virtual mass", "kg"),
              "damping_n_s_per_m": ("damping", "N·s/m"), "friction_mu": ("friction μ", ""),
              "k_n_per_mm": ("spring stiffness", "N/mm"), "c_n_s_per_mm": ("spring damping", "N·s/mm"),
              "zone_mm": ("spring zone width", "mm"), "guide_k_n_per_mm": ("guide stiffness", "N/mm"),
              "guide_lead_mm": ("guided lead", "mm")}
_FREE = ["mass_kg", "damping_n_s_per_m", "friction_mu"]
MODE_PARAMS = {"powered": ["path_speed_mm_s"], "transparent": _FREE, "aan_hard": _FREE,
               "aan_soft": _FREE + ["k_n_per_mm", "c_n_s_per_mm", "zone_mm"],
               "guided": ["path_speed_mm_s"] + _FREE + ["guide_k_n_per_mm", "guide_lead_mm", "zone_mm"]}
CONFIG_ONLY = {"zone_mm", "zone_method"}  # 0x2100:14, 15: configuration state only (docs/device-od.md)
assert set(PARAM_FORM) <= set(PARAMS)

# A trial's assistance level (0: the patient does all the work, 1: the
# device does) where the mode alone decides it: Transparent only follows the
# hand, Powered moves it. In the other modes it is the difficulty's
# (game.Game.assistance_level); a free run of them has none to report.
MODE_ASSISTANCE = {"transparent": 0.0, "powered": 1.0}
