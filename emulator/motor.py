"""The BLDC motor on its ball-screw axis, under the drive's velocity loop: the physics.

One loop period at a time (``loop_us``, on a fixed time grid) the drive
hands the motor a velocity demand (counts/s) and the motor answers with its
new velocity and how far it moved:

* the ``ideal`` plant's loop (``velocity_loop="lag"``): a first-order lag of
  time constant ``velocity_tau_us`` (default 2 ms, ~80 Hz bandwidth), exact
  over the period, whose rate of change is clamped to the acceleration limit
  min(800 rev/s^2, what the 0.22 N.m torque limit leaves after friction and
  the user's force, :meth:`Axis.accel_limit`);
* the ``hardware`` plant's (``"pi"``, gard_emulator.plant): a PI velocity
  loop on the motor's inertia, gains designed for ``bandwidth_hz``, its
  torque clamped at the torque limit (conditional-integration anti-windup),
  and the disturbance torques it has to reject: Coulomb and viscous friction
  and the self-locking screw's drag under the user's force;
* with the power stage off the motor coasts to rest at ``coast_decel_rev_s2``.

Independently of the loop, ``encoder_velocity`` derives the velocity from
encoder count differences through the drive's velocity filter (the PI's
feedback, and 0x606C in both), and ``ripple_torque_fraction`` adds the BLDC's
torque ripple (cogging and commutation, ``ripple_per_rev`` cycles per
revolution).  After each period the motor moves the axis (which may be
blocked), its backlash and the home switch.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Tuple

from .axis import UC_PER_COUNT, Axis
from .limit_switch import LimitSwitch

if TYPE_CHECKING:
    from .drive import DriveConfig

__all__ = ["Motor"]


class Motor:
    """The motor and its axis as the drive's loop sees them (velocities in encoder counts/s)."""

    def __init__(self, axis: Axis, switch: LimitSwitch, c: "DriveConfig"):
        self.axis = axis
        self.switch = switch
        self.config = c
        cpr = axis.config.counts_per_rev
        self.a_hw = c.max_accel_rev_s2 * cpr           # the drive's acceleration limit, counts/s^2
        self.a_lim = self.a_hw                          # ... and what the torque limit leaves of it
        self._coast = c.coast_decel_rev_s2 * cpr
        self._decay = math.exp(-c.loop_us / c.velocity_tau_us)
        self._alpha = 1.0 - self._decay
        self._tau_gain = c.velocity_tau_us * self._alpha      # integral of the decaying error, in us
        self._coast_step = self._coast * c.loop_us * 1e-6
        self._L = c.loop_us
        self.dt_s = c.loop_us * 1e-6                    # the loop period, s
        self.load_force_n = 0.0                         # the user's force along the axis
        self._tmax = c.max_torque_nm
        # the motor in SI units (the PI loop, the torque disturbances)
        ac = axis.config
        self._rad_per_count = 2.0 * math.pi / cpr
        self.j = ac.inertia_kgm2                        # kg.m^2 on the motor shaft
        self.pi = c.velocity_loop == "pi"
        # PI on J*s: crossover wc, zero at wc/4 -> closed loop wc (s + wc/4) / (s + wc/2)^2,
        # whose -3 dB point is 1.2406 wc (|T|^2 = 1/2: u^4 - 1.5 u^2 - 1/16 = 0, u = w / wc)
        wc = 2.0 * math.pi * c.bandwidth_hz / 1.2406
        self.kp = self.j * wc                       # N.m per rad/s
        self.ki = self.kp * wc / 4.0                # N.m per rad
        self.integ = 0.0                            # the PI's integral term, N.m
        self.torque_nm = 0.0                        # the PI's torque command over the last period
        self._stuck = True          # PI: friction holds the rotor (the loop may go quiet)
        self._enc = c.encoder_velocity
        self._alpha_f = 1.0 - math.exp(-2.0 * math.pi * c.velocity_filter_hz * self.dt_s)
        self.v_meas = 0.0                           # the drive's encoder velocity estimate, counts/s
        self._n_prev = axis.pos_uc // UC_PER_COUNT
        self._ripple = c.ripple_torque_fraction * c.max_torque_nm
        self._ripple_n = float(c.ripple_per_rev)
        self._rad_per_uc = self._rad_per_count / UC_PER_COUNT
        lead_m = ac.lead_mm_per_rev * 1e-3
        # the self-locking screw (efficiency eta < 1/2) against the user's force F: driving
        # against F takes |F| lead / (2 pi eta); moving with F still takes |F| lead (1/eta - 2) / (2 pi)
        self._drag_against = lead_m / (2.0 * math.pi * ac.screw_efficiency)
        self._drag_with = max(0.0, lead_m * (1.0 / ac.screw_efficiency - 2.0) / (2.0 * math.pi))
        self._friction = ac.friction_nm
        self._viscous = ac.viscous_nm_per_rad_s
        self._play = ac.backlash_mm > 0.0
        self._switch_ideal = ac.transmission_ideal
        # beyond this the carriage and the motor side are both far past the switch's release
        # point (their difference is < 0.2 mm for any lead-error class up to C10 and 1 kN)
        self._switch_far_uc = int(5.0 * axis.uc_per_mm)
        self.v = 0.0                                # velocity, counts/s
        self._last_dv = 0.0

    # ------------------------------------------------------------- observed
    def velocity_actual(self) -> int:
        """0x606C: the loop's velocity, or with encoder_velocity the drive's own estimate."""
        return int(round(self.v_meas if self._enc else self.v))

    def torque_actual(self, rated_mnm: int) -> int:
        """0x6077: torque in per mille of the rated torque ``rated_mnm`` (mN.m, 0x6076)."""
        rated = rated_mnm / 1000.0
        if self.pi:
            return max(-32768, min(32767, int(round(1000.0 * self.torque_nm / rated))))
        ax = self.axis
        alpha = self._last_dv / self.dt_s / ax.config.counts_per_rev * 6.283185307179586
        t = ax.config.inertia_kgm2 * alpha
        if self.v:
            t += ax.config.friction_nm if self.v > 0 else -ax.config.friction_nm
        return max(-32768, min(32767, int(round(1000.0 * t / rated))))

    def at_rest(self, torque_on: bool) -> bool:
        """Nothing moves and nothing will until an input changes: the rotor stopped (and the
        velocity estimate settled; the PI's rotor held by friction, or no torque at all)."""
        return self.v == 0.0 and (not self._enc or self.v_meas == 0.0) and (not self.pi or self._stuck
                                                                             or not torque_on)

    # ------------------------------------------------------------- inputs
    def update_accel_limit(self, max_torque_permille: int) -> None:
        """The acceleration the torque limit (0x6072, per mille of the rated) leaves under the user's force."""
        tmax = self.config.max_torque_nm * max_torque_permille / 1000.0
        self._tmax = tmax
        a = self.axis.accel_limit(tmax, self.load_force_n)
        self.a_lim = min(self.a_hw, a)

    def reset_integrator(self) -> None:
        self.integ = 0.0

    # ------------------------------------------------------------- one period
    def lag_step(self, v: float, dem: float) -> Tuple[float, float, bool]:
        """The first-order loop over one period from ``v`` toward ``dem``: (new velocity counts/s,
        motion in micro-counts, held back by the torque limit).  Exact over the step unless the
        acceleration limit binds; a torque ripple shifts the lag's equilibrium by tau * ripple / J."""
        L = self._L
        e = v - dem
        if self._ripple and (v != 0.0 or dem != 0.0):   # (at rest friction holds the rotor)
            dem_eff = dem + self.config.velocity_tau_us * 1e-6 * self._ripple_accel(v)
            e = v - dem_eff
        else:
            dem_eff = dem
        dv = -e * self._alpha
        amax = self.a_lim * self.dt_s
        if dv > amax or dv < -amax:
            v_new = v + (amax if dv > 0 else -amax)
            return v_new, (v + v_new) * (0.5 * L), self.a_lim < self.a_hw
        v_new = dem_eff + e * self._decay
        d_uc = dem_eff * L + e * self._tau_gain
        if -1e-6 < v_new - dem < 1e-6:
            v_new = dem           # converged: lets the loop go quiet at rest
        return v_new, d_uc, False

    def pi_step(self, v: float, dem: float) -> Tuple[float, float, bool]:
        """One period of the PI velocity loop: (new velocity counts/s, motion in micro-counts,
        torque saturated).  The torque is held over the period (a digital drive's current
        command); the motor integrates it exactly, friction stops it at zero velocity."""
        k = self._rad_per_count
        dts = self.dt_s
        self._stuck = False
        e = (dem - (self.v_meas if self._enc else v)) * k      # rad/s
        tmax = self._tmax
        integ = self.integ
        u = self.kp * e + integ
        sat = u > tmax or u < -tmax
        if not sat or (u > 0.0) != (e > 0.0):           # conditional integration (anti-windup)
            integ += self.ki * e * dts
            integ = tmax if integ > tmax else (-tmax if integ < -tmax else integ)
            self.integ = integ
            u = self.kp * e + integ
        tau = tmax if u > tmax else (-tmax if u < -tmax else u)
        self.torque_nm = tau
        drive = tau + self._ripple_accel(v) * self.j * k if self._ripple else tau
        f = self.load_force_n
        w = v * k
        j = self.j
        fric = self._friction
        if w != 0.0:
            sgn = 1.0 if w > 0.0 else -1.0
            drag = (f if f > 0.0 else -f) * (self._drag_with if f * sgn > 0.0 else self._drag_against)
            a = (drive - sgn * (fric + drag) - self._viscous * w) / j
            w_new = w + a * dts
            if w_new * sgn < 0.0:                       # friction stops it within the period
                dist = -w * w / (2.0 * a)
                w_new = 0.0
            else:
                dist = (w + w_new) * 0.5 * dts
        else:
            sgn = 1.0 if drive > 0.0 else -1.0
            drag = (f if f > 0.0 else -f) * (self._drag_with if f * sgn > 0.0 else self._drag_against)
            static = fric + drag
            if -static <= drive <= static:              # sticks
                self._stuck = True
                return 0.0, 0.0, sat
            a = (drive - sgn * static) / j
            w_new = a * dts
            dist = 0.5 * a * dts * dts
        return w_new / k, dist / k * UC_PER_COUNT, sat

    def coast_step(self, v: float) -> Tuple[float, float]:
        """No torque: (new velocity, motion in micro-counts) coasting to rest; the PI is reset."""
        self.integ = 0.0
        self.torque_nm = 0.0
        if v == 0.0:
            return 0.0, 0.0
        c = self._coast_step
        v_new = 0.0 if -c <= v <= c else (v - c if v > 0 else v + c)
        return v_new, (v + v_new) * (0.5 * self._L)

    def _ripple_accel(self, v: float) -> float:
        """Motor acceleration (counts/s^2) from the torque ripple, averaged over the rotor
        angle this step sweeps at velocity ``v`` (no aliasing at any speed)."""
        n = self._ripple_n
        a0 = n * self.axis.pos_uc * self._rad_per_uc + self.config.ripple_phase_rad
        da = n * v * self._rad_per_count * self.dt_s
        if -1e-6 < da < 1e-6:
            avg = math.sin(a0)
        else:
            avg = (math.cos(a0) - math.cos(a0 + da)) / da
        return self._ripple * avg / self.j / self._rad_per_count

    def settle(self, v_prev: float, v_new: float, t: int) -> None:
        """End of the period ending at ``t``: the new velocity, the encoder's estimate, the
        backlash under the user's force and the home switch at the carriage."""
        self._last_dv = v_new - v_prev
        self.v = v_new
        ax = self.axis
        if self._enc:
            # the drive's velocity estimate: count difference over the loop period, filtered
            n = ax.pos_uc // UC_PER_COUNT
            raw = (n - self._n_prev) / self.dt_s
            self._n_prev = n
            vm = self.v_meas + self._alpha_f * (raw - self.v_meas)
            if raw == 0.0 and v_new == 0.0 and -0.5 < vm < 0.5:
                vm = 0.0                  # at rest the estimate settles (lets the loop go quiet)
            self.v_meas = vm
        if self._play:
            ax.update_play(self.load_force_n)
        if self._switch_ideal or ax.pos_uc > self._switch_far_uc:
            self.switch.check(t, ax.pos_uc)
        else:                               # near home the carriage's own position trips the switch
            self.switch.check(t, ax.carriage_uc(self.load_force_n))
