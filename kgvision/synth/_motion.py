"""Motions and silhouettes: what the renderers draw, kept apart from how it is drawn.

The default generators here are simple closed-form physics; a later issue feeds the same
renderers with motions from the DEM (``kgsim``), so every renderer takes one of these
dataclasses and never generates motion itself. Lab conventions (docs/lab_format.md):
mm, s, deg; physical y upward.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

G = 9.81  # m/s^2, standard gravity
G_MM = G * 1000.0


@dataclass(frozen=True)
class StalkShape:
    """A chopped stalk seen from the side: a cylinder of ``length_mm`` by ``diameter_mm``
    (paper: 24 mm cut length, diameter classes 14-23 mm)."""

    length_mm: float = 24.0
    diameter_mm: float = 18.3

    def half_height_mm(self, angle_deg):
        """Half the vertical extent of the side-view rectangle at a given tilt."""
        a = np.radians(angle_deg)
        return 0.5 * self.length_mm * np.abs(np.sin(a)) + 0.5 * self.diameter_mm * np.abs(np.cos(a))


@dataclass(frozen=True)
class Motion:
    """A rigid stalk's planar motion: centroid (mm, y up) and the long axis' angle (deg,
    counter-clockwise from +x) sampled at times ``t_s``. Renderers interpolate linearly, so
    sample densely (the default generators use 20 kHz)."""

    t_s: np.ndarray
    x_mm: np.ndarray
    y_mm: np.ndarray
    angle_deg: np.ndarray

    def at(self, t):
        t = np.asarray(t, float)
        return (np.interp(t, self.t_s, self.x_mm), np.interp(t, self.t_s, self.y_mm),
                np.interp(t, self.t_s, self.angle_deg))


# ----------------------------------------------------------------------------------- bounce

@dataclass(frozen=True)
class BounceMotion(Motion):
    """A bounce trial's motion. Optional exact event times (from the generator); truth is
    computed from the samples with ``bounce_truth`` either way."""

    t_release_s: float = 0.0
    t_contact_s: float = math.nan
    t_apex_s: float = math.nan


def bounce_motion(H0_mm: float, e: float, shape: StalkShape = StalkShape(), *,
                  angle0_deg: float = 0.0, spin0_dps: float = 0.0, spin1_dps: float = 200.0,
                  vx1_mps: float = 0.05, pre_s: float = 0.03, post_s: float = 0.04,
                  n_bounces: int = 2, rate_hz: float = 20000.0, x0_mm: float = 0.0,
                  plate_y_mm: float = 0.0) -> BounceMotion:
    """Release from rest, free fall of ``H0_mm`` (centroid) to first contact, rebound with the
    normal restitution coefficient ``e`` and a spin, ballistic flight under gravity, further
    impacts with the same ``e``.

    The restitution law v_out = e * v_in for the centroid's vertical speed gives an apex
    ``H1 = e**2 * H0`` above the first-contact centroid (paper Eq. 3: ``e = sqrt(H1/H0)``).
    Contact happens when the stalk's lowest point reaches ``plate_y_mm``, so the centroid's
    contact height depends on the stalk's tilt at that instant.
    """
    def yc(ang):  # centroid height at contact for a tilt
        return plate_y_mm + float(shape.half_height_mm(ang))

    # phase 0: rest, phase 1: fall.  With a spin during the fall the tilt at contact is
    # angle0 + spin0*T and T = sqrt(2 H0/g) does not depend on the contact height.
    T_fall = math.sqrt(2 * H0_mm / G_MM)
    ang_c = angle0_deg + spin0_dps * T_fall
    y_contact = yc(ang_c)
    y_rel = y_contact + H0_mm
    t_rel = pre_s
    t_c = t_rel + T_fall
    segs_t = [np.arange(0.0, t_c, 1.0 / rate_hz)]
    tt = segs_t[0]
    tf = np.clip(tt - t_rel, 0, None)
    ys = [y_rel - 0.5 * G_MM * tf ** 2]
    xs = [np.full_like(tt, x0_mm)]
    angs = [angle0_deg + spin0_dps * tf]
    v_in = G_MM * T_fall
    x_c, t0, y0, a0 = x0_mm, t_c, y_contact, ang_c
    vx = vx1_mps * 1000.0
    spin = spin1_dps
    t_apex = math.nan
    for k in range(n_bounces):
        v_out = e * v_in
        if k == 0:
            t_apex = t0 + v_out / G_MM
        # next contact: first root of y(t) - yc(angle(t)) after t0 (tilt changes in flight)
        def gap(tau):
            return y0 + v_out * tau - 0.5 * G_MM * tau ** 2 - yc(a0 + spin * tau)
        tmax = 2 * v_out / G_MM + 0.2
        grid = np.linspace(1e-5, tmax, 4000)
        g = np.array([gap(s) for s in grid])
        idx = np.nonzero((g[:-1] > 0) & (g[1:] <= 0))[0]
        last = k == n_bounces - 1
        if len(idx) == 0:
            tau_end = tmax
        else:
            tau_end = brentq(gap, grid[idx[0]], grid[idx[0] + 1], xtol=1e-12)
        span = tau_end + (post_s if last else 0.0)
        tau = np.arange(1.0 / rate_hz, span, 1.0 / rate_hz) if not last else \
            np.arange(1.0 / rate_hz, tau_end, 1.0 / rate_hz)
        ys.append(y0 + v_out * tau - 0.5 * G_MM * tau ** 2)
        xs.append(x_c + vx * tau)
        angs.append(a0 + spin * tau)
        segs_t.append(t0 + tau)
        if last:
            # after the last recorded impact the stalk settles on the plate
            y_end = y0 + v_out * tau_end - 0.5 * G_MM * tau_end ** 2
            a_end = a0 + spin * tau_end
            tail = np.arange(tau_end, tau_end + post_s, 1.0 / rate_hz)
            segs_t.append(t0 + tail)
            ys.append(np.full_like(tail, y_end))
            xs.append(np.full_like(tail, x_c + vx * tau_end))
            angs.append(np.full_like(tail, a_end))
            break
        v_in = G_MM * tau_end - v_out                 # speed at the next impact
        x_c = x_c + vx * tau_end
        y0 = y0 + v_out * tau_end - 0.5 * G_MM * tau_end ** 2
        a0 = a0 + spin * tau_end
        t0 = t0 + tau_end
        vx *= 0.6
        spin *= -0.5
    t = np.concatenate(segs_t)
    # insert the exact contact and apex instants so sample-based truth equals the analytic one
    extra_t = [t_c, t_apex]
    extra = [(t_c, x0_mm, y_contact, ang_c),
             (t_apex, x0_mm + vx1_mps * 1000 * (t_apex - t_c), y_contact + e * e * H0_mm,
              ang_c + spin1_dps * (t_apex - t_c))]
    x = np.concatenate(xs)
    y = np.concatenate(ys)
    a = np.concatenate(angs)
    keep = ~np.isin(np.round(t * 1e9), np.round(np.array(extra_t) * 1e9))
    t, x, y, a = t[keep], x[keep], y[keep], a[keep]
    t = np.concatenate([t, [p[0] for p in extra]])
    x = np.concatenate([x, [p[1] for p in extra]])
    y = np.concatenate([y, [p[2] for p in extra]])
    a = np.concatenate([a, [p[3] for p in extra]])
    o = np.argsort(t, kind="stable")
    return BounceMotion(t[o], x[o], y[o], a[o], t_release_s=t_rel, t_contact_s=t_c,
                        t_apex_s=t_apex)


def bounce_truth(m: Motion) -> dict:
    """Truth as the contract defines it, from the samples: the first contact is the first
    local minimum of the centroid height after the release (the first sample where the
    height stops decreasing), H0 the drop to it from the release height, H1 the highest point
    after it until the next contact."""
    y = np.asarray(m.y_mm, float)
    dy = np.diff(y)
    falling = np.nonzero(dy < 0)[0]
    if len(falling) == 0:
        raise ValueError("motion never falls")
    i0 = falling[0]
    after = np.nonzero(dy[i0:] > 0)[0]
    if len(after) == 0:
        raise ValueError("motion never bounces")
    ic = i0 + after[0]
    rest = np.nonzero(dy[ic:] < 0)[0]
    ia = ic + (rest[0] if len(rest) else len(y) - 1 - ic)
    H0 = y[0] - y[ic]
    H1 = y[ic:ia + 1].max() - y[ic]
    return {"H0_mm": float(H0), "H1_mm": float(H1), "e": float(math.sqrt(H1 / H0))}


# ------------------------------------------------------------------------------------ throw

def throw_motion(speed_mps: float, angle_deg: float, *, drag_per_m: float = 0.0,
                 floor_mm: float = -350.0, spin_dps: float = 900.0, angle0_deg: float = 0.0,
                 rate_hz: float = 5000.0, past_floor_mm: float = 30.0) -> Motion:
    """Flight of a stalk leaving the outlet (origin) at ``speed_mps`` and ``angle_deg`` above
    the horizontal, under gravity and optional quadratic air drag a = -k |v| v with
    ``k = rho Cd A / (2 m)`` in 1/m (Crowe, Engineering Fluid Mechanics, drag force), until
    the centroid is ``past_floor_mm`` below the landing level ``floor_mm``."""
    k = drag_per_m

    def rhs(t, s):
        x, y, vx, vy = s
        v = math.hypot(vx, vy)
        return [vx, vy, -k * v * vx, -G - k * v * vy]

    def below(t, s):
        return s[1] - (floor_mm - past_floor_mm) / 1000.0
    below.terminal = True
    below.direction = -1
    a = math.radians(angle_deg)
    sol = solve_ivp(rhs, (0, 10.0), [0, 0, speed_mps * math.cos(a), speed_mps * math.sin(a)],
                    events=below, rtol=1e-10, atol=1e-12, dense_output=True)
    t_end = sol.t_events[0][0] if len(sol.t_events[0]) else sol.t[-1]
    t = np.arange(0, t_end, 1.0 / rate_hz)
    s = sol.sol(t)
    return Motion(t, s[0] * 1000.0, s[1] * 1000.0, angle0_deg + spin_dps * t)


def throw_truth(m: Motion, floor_mm: float) -> dict:
    """Distance from the outlet to where the centroid path crosses the landing level, and the
    launch velocity from the first two samples (the motion's initial velocity)."""
    y = np.asarray(m.y_mm) - floor_mm
    i = np.nonzero((y[:-1] > 0) & (y[1:] <= 0))[0]
    if len(i) == 0:
        raise ValueError("trajectory never reaches the landing level")
    i = i[-1]
    f = y[i] / (y[i] - y[i + 1])
    # linear interpolation between samples 0.2 ms apart: error ~ g dt^2/8 = 5e-5 mm
    dist = m.x_mm[i] + f * (m.x_mm[i + 1] - m.x_mm[i])
    dt = m.t_s[1] - m.t_s[0]
    vx = (m.x_mm[1] - m.x_mm[0]) / dt
    vy = (m.y_mm[1] - m.y_mm[0]) / dt + 0.5 * G_MM * dt     # undo gravity's first-step bias
    return {"distance_mm": float(dist), "launch_speed_mps": float(math.hypot(vx, vy) / 1000),
            "launch_angle_deg": float(math.degrees(math.atan2(vy, vx)))}


def ballistic_range_mm(speed_mps, angle_deg, drop_mm):
    """Drag-free range to a level ``drop_mm`` below the launch point (projectile motion,
    e.g. Halliday, Resnick & Walker, Fundamentals of Physics, ch. 4)."""
    a = math.radians(angle_deg)
    vx, vy = speed_mps * math.cos(a), speed_mps * math.sin(a)
    h = drop_mm / 1000.0
    t = (vy + math.sqrt(vy * vy + 2 * G * h)) / G
    return vx * t * 1000.0


def speed_for_range(distance_mm, angle_deg, drop_mm, drag_per_m=0.0):
    """Launch speed giving a wanted landing distance (root of the range function)."""
    def f(v):
        if drag_per_m == 0:
            return ballistic_range_mm(v, angle_deg, drop_mm) - distance_mm
        m = throw_motion(v, angle_deg, drag_per_m=drag_per_m, floor_mm=-drop_mm,
                         rate_hz=2000.0, spin_dps=0)
        return throw_truth(m, -drop_mm)["distance_mm"] - distance_mm
    return brentq(f, 0.2, 30.0, xtol=1e-9)


# ------------------------------------------------------------------------------------ slope

@dataclass(frozen=True)
class SlopeMotion:
    """Tilting-plate trial: plate angle (deg) and the stalk pair's slide along the plate (mm,
    downhill positive) at times ``t_s``."""

    t_s: np.ndarray
    plate_angle_deg: np.ndarray
    slide_mm: np.ndarray
    t_onset_s: float = math.nan


def slope_motion(mu: float, *, rate_dps: float = 2.0, pre_s: float = 0.5, post_s: float = 1.0,
                 kinetic_ratio: float = 0.85, rate_hz: float = 1000.0) -> SlopeMotion:
    """The plate tilts from 0 deg at a constant rate; the pair sticks while tan(angle) < mu
    (Coulomb static friction: paper Eq. 1, mu = tan(angle at onset)), then slides with
    acceleration g (sin a - mu_k cos a), mu_k = ``kinetic_ratio`` * mu."""
    a_on = math.degrees(math.atan(mu))
    t_on = pre_s + a_on / rate_dps
    t = np.arange(0.0, t_on + post_s, 1.0 / rate_hz)
    ang = np.clip(t - pre_s, 0, None) * rate_dps
    mk = kinetic_ratio * mu
    s = np.zeros_like(t)
    v = 0.0
    dt = 1.0 / rate_hz
    for i in range(1, len(t)):
        if t[i] <= t_on:
            continue
        ar = math.radians(ang[i])
        acc = G_MM * (math.sin(ar) - mk * math.cos(ar))
        v = max(v + acc * dt, 0.0)
        s[i] = s[i - 1] + v * dt
    return SlopeMotion(t, ang, s, t_onset_s=t_on)


# ------------------------------------------------------------------------------------- pile

@dataclass(frozen=True)
class PileProfile:
    """Silhouette of a pile on the plate, seen from the front: two straight flanks at
    ``angle_left_deg`` / ``angle_right_deg`` meeting under a rounded top (a circular blend of
    radius ``top_radius_mm``), spreading at the toe into a concave tail of ``toe_mm`` length.
    Heights in mm above the plate, x in mm from the pile's axis."""

    angle_left_deg: float = 26.2
    angle_right_deg: float = 26.2
    height_mm: float = 75.0           # apex of the straight flanks' intersection
    top_radius_mm: float = 30.0
    toe_mm: float = 12.0
    x_apex_mm: float = 0.0
    rough_mm: float = 0.6             # small bumps of the stalks on the surface
    seed: int = 0

    def height(self, x_mm):
        x = np.asarray(x_mm, float) - self.x_apex_mm
        tl = math.tan(math.radians(self.angle_left_deg))
        tr = math.tan(math.radians(self.angle_right_deg))
        hl = self.height_mm + tl * x           # left flank (x < 0)
        hr = self.height_mm - tr * x
        # rounded top: smooth minimum of the two flanks (circular-arc-like blend of width
        # ~top_radius), exact straight lines away from the top
        k = self.top_radius_mm * (tl + tr) / 4
        hmin = np.minimum(hl, hr)
        dd = np.abs(hl - hr)
        h = hmin - np.where(dd < k, (k - dd) ** 2 / (4 * k), 0.0)
        # toe: flanks bend into a tail that reaches the plate 'toe_mm' further out
        toe_h = tl * self.toe_mm * 0.5
        h = np.where(h < toe_h, toe_h * np.exp((h - toe_h) / toe_h) if toe_h > 0 else h, h)
        rng = np.random.default_rng(self.seed)
        ph = rng.uniform(0, 2 * np.pi, 3)
        bumps = self.rough_mm * (np.sin(x / 3.1 + ph[0]) * 0.5 + np.sin(x / 1.7 + ph[1]) * 0.3
                                 + np.sin(x / 7.3 + ph[2]) * 0.2)
        h = h + bumps * (h > toe_h)
        return np.where(h > 0.02 * max(toe_h, 1e-9), h, 0.0)

    def straight_span_mm(self):
        """The x ranges (left, right) where each flank is the exact straight line."""
        tl = math.tan(math.radians(self.angle_left_deg))
        tr = math.tan(math.radians(self.angle_right_deg))
        k = self.top_radius_mm * (tl + tr) / 4
        toe_h = tl * self.toe_mm * 0.5
        # top blend ends where |hl - hr| = k; flanks leave the toe above toe_h
        xl_top = -k / (tl + tr)
        xr_top = k / (tl + tr)
        xl_toe = (toe_h - self.height_mm) / tl
        xr_toe = (self.height_mm - toe_h) / tr
        return ((xl_toe + self.x_apex_mm, xl_top + self.x_apex_mm),
                (xr_top + self.x_apex_mm, xr_toe + self.x_apex_mm))
