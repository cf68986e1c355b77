"""Small synthetic media with known truth, drawn in a few lines each (numpy/cv2)."""
import math
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

G = 9.81


def grid_image(h, w, pitch, rot_deg=0.0, seed=0, noise=2.0, light=0.2):
    """Coordinate paper: dark lines every ``pitch`` px, rotated, with a light gradient."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    th = math.radians(rot_deg)
    u = xx * math.cos(th) + yy * math.sin(th)
    v = -xx * math.sin(th) + yy * math.cos(th)
    du = np.abs(((u / pitch) + 0.5) % 1 - 0.5) * pitch
    dv = np.abs(((v / pitch) + 0.5) % 1 - 0.5) * pitch
    line = np.clip(1.5 - np.minimum(du, dv), 0, 1)
    img = (215 - 70 * line) * (1 - light / 2 + light * xx / w)
    return img + rng.normal(0, noise, (h, w)).astype(np.float32)


def _box(img, cx, cy, L, T, ang, val):
    ca, sa = math.cos(ang), math.sin(ang)
    p = np.array([[-L / 2, -T / 2], [L / 2, -T / 2], [L / 2, T / 2], [-L / 2, T / 2]])
    p = p @ np.array([[ca, -sa], [sa, ca]]).T + [cx, cy]
    cv2.fillPoly(img, [np.round(p * 16).astype(np.int32)], float(val), cv2.LINE_AA, shift=4)


def bounce_frames(H0=200.0, e=0.5, s=1.0, fps=500.0, h=300, w=160, y_contact=260.0,
                  seed=0, noise=2.0, L=30, T=10, spin=4.0, drift_px_s=0.0, pre_s=0.02,
                  n=None, visible=True, flicker=0.0):
    """A tumbling stalk released from rest, falling H0 (centroid) to first contact at row
    ``y_contact``, rebounding with restitution e. Yields uint8 frames; truth in mm.
    ``flicker``: the whole frame's brightness swings by that fraction at 100 Hz (AC lamps)."""
    g = G * 1000 / s                                   # px / s^2
    bg = grid_image(h, w, 10 / s, rot_deg=1.5, seed=seed, noise=0)
    bg[int(y_contact + 20):] = 90
    rng = np.random.default_rng(seed)
    h0 = H0 / s
    t_f = math.sqrt(2 * h0 / g)
    v1 = e * math.sqrt(2 * g * h0)
    n = n or int((pre_s + t_f + 2 * v1 / g + 0.03) * fps)
    frames = []
    for i in range(n):
        t = i / fps
        if t < pre_s:
            yc, ph = y_contact - h0, 0.3
        elif t < pre_s + t_f:
            tt = t - pre_s
            yc, ph = y_contact - h0 + 0.5 * g * tt * tt, 0.3 + spin * tt
        else:
            tt, vv = t - pre_s - t_f, v1
            while tt > 2 * vv / g and vv > 1:
                tt -= 2 * vv / g
                vv *= e
            yc, ph = y_contact - vv * tt + 0.5 * g * tt * tt, 0.3 + spin * t_f + 2 * tt
        img = bg.copy()
        if visible:
            _box(img, w / 2 + drift_px_s * t, yc, L, T, ph, 60)
        img *= np.float32(1 + flicker * math.sin(2 * math.pi * 100.0 * t))
        img += rng.normal(0, noise, img.shape).astype(np.float32)
        frames.append(np.clip(img, 0, 255).astype(np.uint8))
    return frames, {"H0_mm": H0, "H1_mm": e * e * H0, "e": e}


def pile_image(aL=30.0, aR=35.0, h=360, w=640, base=300, seed=0, noise=3.0, sticks=8,
               light=True, height=180.0):
    """Dark pile with straight flanks, rounded top, stalk ends sticking out, uneven light."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    img = np.full((h, w), 200, np.float32)
    if light:
        img *= (0.7 + 0.5 * xx / w) * (1 - 0.2 * ((yy / h) - 0.5) ** 2)
    ax, ay = w / 2, base - height
    tl, tr = math.tan(math.radians(aL)), math.tan(math.radians(aR))
    pts = [(ax - height / tl, base), (ax - 15 / tl, ay + 15), (ax, ay + 8),
           (ax + 15 / tr, ay + 15), (ax + height / tr, base)]
    m = np.zeros((h, w), np.float32)
    cv2.fillPoly(m, [np.round(np.array(pts) * 16).astype(np.int32)], 1.0, cv2.LINE_AA, shift=4)
    for k in range(sticks):
        fr = rng.uniform(0.25, 0.75)
        yk = base - fr * height
        if k % 2 == 0:
            xk, ang = ax - (1 - fr) * height / tl, math.pi + rng.uniform(-0.6, 0.6)
        else:
            xk, ang = ax + (1 - fr) * height / tr, rng.uniform(-0.6, 0.6)
        Ls = rng.uniform(16, 30)
        # a stalk end stuck in the flank, sticking out by about half its length
        _box(m, xk + 0.4 * Ls * math.cos(ang), yk - 0.4 * Ls * math.sin(ang), Ls, 7, -ang, 1.0)
    m[base:base + 20] = 1.0
    img = img * (1 - 0.65 * m)
    img = cv2.GaussianBlur(img, (0, 0), 1.0) + rng.normal(0, noise, (h, w))
    return np.clip(img, 0, 255).astype(np.uint8)


def throw_scene(v=3.0, ang=15.0, s=2.0, fps=100.0, h=300, w=640, outlet=(40.0, 100.0),
                floor=280.0, seed=0, noise=2.0, photo=False, every=3, L=12, T=5):
    """Drag-free throw from the outlet; frames (list) or one multi-exposure photo."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    bg = (60 * (0.8 + 0.4 * xx / w)).astype(np.float32)
    cv2.rectangle(bg, (0, int(outlet[1]) - 30), (int(outlet[0]) - 5, int(outlet[1]) + 30), 150, -1)
    cv2.line(bg, (0, int(floor)), (w, int(floor)), 140, 1)
    vx, vy = v * math.cos(math.radians(ang)), v * math.sin(math.radians(ang))
    yf = (outlet[1] - floor) * s / 1000
    tl = (vy + math.sqrt(vy * vy - 2 * G * yf)) / G
    truth = {"distance_mm": vx * tl * 1000, "launch_speed_mps": v, "launch_angle_deg": ang}
    n = int(tl * fps) + 2

    def draw(img, t):
        X = outlet[0] + vx * t * 1000 / s
        Y = outlet[1] - (vy * t - 0.5 * G * t * t) * 1000 / s
        _box(img, X, Y, L, T, 3 * t, 220)

    if photo:
        img = bg.copy()
        for i in range(1, n, every):
            draw(img, i / fps)
        img += rng.normal(0, noise, img.shape).astype(np.float32)
        return np.clip(img, 0, 255).astype(np.uint8), truth
    frames = []
    for i in range(n + 4):
        img = bg.copy()
        if i < n:
            draw(img, i / fps)
        img += rng.normal(0, noise, img.shape).astype(np.float32)
        frames.append(np.clip(img, 0, 255).astype(np.uint8))
    return frames, truth


def slope_frames(theta_s=20.0, mu_k=0.3, rate=8.0, fps=30.0, s=0.5, h=240, w=400,
                 hinge=(360.0, 200.0), L=300, T=8, seed=0, noise=2.0, slide=True):
    """Plate hinged at its right end tilting at ``rate`` deg/s; a stalk on it starts to slide
    (downhill, towards the hinge) at ``theta_s``; a bench below spans the width."""
    g = G * 1000 / s
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    bg = np.full((h, w), 200, np.float32) * (0.8 + 0.3 * xx / w)
    bg[int(hinge[1]) + T + 6:] = 80
    t_on = theta_s / rate
    n = int((t_on + 1.0) * fps)
    pos, vel, tt, dt = 250.0, 0.0, 0.0, 2e-4
    frames = []
    for i in range(n):
        t = i / fps
        while tt < t:
            th = math.radians(rate * tt)
            if slide and tt >= t_on:
                vel += max(g * (math.sin(th) - mu_k * math.cos(th)), 0.0) * dt
                pos -= vel * dt
            tt += dt
        th = math.radians(rate * t)
        u = np.array([-math.cos(th), -math.sin(th)])        # from hinge up the plate
        nrm = np.array([-math.sin(th), math.cos(th)]) * -1  # upward normal (y down)
        H = np.array(hinge)
        p = [H, H + u * L, H + u * L - nrm * T, H - nrm * T]
        img = bg.copy()
        cv2.fillPoly(img, [np.round(np.array(p) * 16).astype(np.int32)], 90.0, cv2.LINE_AA,
                     shift=4)
        c = H + u * max(pos, 20) + nrm * 6
        q = [c - u * 15 - nrm * 6, c + u * 15 - nrm * 6, c + u * 15 + nrm * 6, c - u * 15 + nrm * 6]
        cv2.fillPoly(img, [np.round(np.array(q) * 16).astype(np.int32)], 120.0, cv2.LINE_AA,
                     shift=4)
        img += rng.normal(0, noise, img.shape).astype(np.float32)
        frames.append(np.clip(img, 0, 255).astype(np.uint8))
    return frames, {"angle_deg": theta_s, "mu": math.tan(math.radians(theta_s))}


@pytest.fixture
def draw():
    return SimpleNamespace(grid_image=grid_image, bounce_frames=bounce_frames,
                           pile_image=pile_image, throw_scene=throw_scene,
                           slope_frames=slope_frames)
