"""``gard demo``: a short session of every mode on the simulated device (the
C core against the drive/plant model), printing each mode's errors beside
the paper's. The full HIL session (firmware + emulator) builds on this."""
from __future__ import annotations

import sys
import time

from . import experiments as E


def _row(name, ours, paper, unit, better="lower", comparison=False):
    """One printed row and whether it meets the target. A ``comparison`` row is shown beside
    the others, marked as such, and not counted (its verdict is None)."""
    ok = ours <= paper if better == "lower" else ours >= paper
    mark = "(comparison, not counted)" if comparison else ("ok" if ok else "MISSED")
    return f"  {name:38s} {ours:10.5f} {paper:10.5f} {unit:6s} {mark}", None if comparison else ok


def main(quick: bool = False) -> int:
    t0 = time.time()
    scale = 0.5 if quick else 1.0
    rows = []
    print("GARD demo: every mode on the C core with speed/acceleration-limited drives (1 kHz)\n")
    print(f"  {'experiment':38s} {'ours':>10s} {'paper':>10s} unit")

    print("Powered Mode (Fig. 6), 50 mm/s, 0.5 mm band; MAE = distance outside the band")
    maes = []
    for shape in ("lemniscate", "circle", "hand_closed", "hand_line"):
        r = E.run_powered(shape, laps_s=20.0 * scale)
        maes.append(r["mae_mm"])
        line, ok = _row(f"{shape} MAE", r["mae_mm"], E.PAPER["powered_mae_mm"][shape], "mm")
        rows.append(ok)
        print(line + f"   (to ideal curve: mean {r['ideal_mean_mm']:.3f}, max {r['ideal_max_mm']:.3f} mm)")
    line, ok = _row("mean of the four", sum(maes) / 4, E.PAPER["powered_mae_mm"]["mean"], "mm")
    rows.append(ok)
    print(line)

    print("Transparent Mode admittance (Table 2), mu = 0.02, circular motion; velocity MAE x / y")
    for mass in (5, 10, 15, 20, 25, 30):
        r = E.run_transparent_mass(mass, seconds=12.0 * scale)
        (ex, ey), (px, py) = r["vel_mae_mm_s"], E.PAPER["transparent_vel_mae_mm_s"][mass]
        for axis, o, p in (("x", ex, px), ("y", ey, py)):
            line, ok = _row(f"{mass:2d} kg {axis} (force {r['mean_force_n']:.1f} N)", o, p, "mm/s")
            rows.append(ok)
            print(line)

    print("Transparent Mode in a recorded ROM (Fig. 8), pushing against the boundary")
    r = E.run_rom(seconds=8.0 * scale)
    line, ok = _row("max distance outside the ROM", r["max_outside_mm"], 0.25, "mm")
    rows.append(ok)
    print(line + "   (target: within one cell)")

    print("Assist-As-Needed hard boundary with force noise (Table 3)")
    for shape in ("circle", "hand"):
        for noise in (0.0, 3.8, 7.7):
            r = E.run_aan_hard(shape, noise, seconds=10.0 * scale)
            line, ok = _row(f"{shape} {noise} N", r["mae_mm"], E.PAPER["aan_hard_mae_mm"][(shape, noise)], "mm")
            rows.append(ok)
            print(line + f"   (mean speed {r['mean_speed_mm_s']:.0f} mm/s)")

    print("Assist-As-Needed soft boundary: 14 cm impedance zone hold test (Fig. 10), R^2 vs Hooke")
    for method in ("distance", "paper"):
        r = E.run_spring_zone(method)
        # the paper's convolution field is shown for comparison: our device uses the distance field
        line, ok = _row(f"{method} field R^2", r["r2"], 0.999, "", better="higher", comparison=method == "paper")
        rows.append(ok)
        print(line + f"   (k fit {r['k_fit_n_per_mm']:.4f} vs set {r['k_set_n_per_mm']} N/mm)")

    print("Robot-guided path following (§6.6), circle, 30 mm/s")
    r = E.run_guided(seconds=15.0 * scale)
    line, ok = _row("max distance outside the band", r["max_outside_mm"], 0.25, "mm")
    rows.append(ok)
    print(line + f"   (mean speed {r['mean_speed_mm_s']:.1f} mm/s)")

    counted = [ok for ok in rows if ok is not None]
    shown = len(rows) - len(counted)
    print(f"\n{sum(counted)} of {len(counted)} figures at or better than the target"
          + (f" ({shown} row{'s' if shown > 1 else ''} shown for comparison only)" if shown else "")
          + f", in {time.time() - t0:.1f} s")
    return 0 if all(counted) else 1


if __name__ == "__main__":
    sys.exit(main())
