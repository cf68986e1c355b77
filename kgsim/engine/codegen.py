"""Generate, cache and load the step loop specialised for a set of active effects.

The generated module = hook functions for the active effects + the template in
loop_template.py (below its marker). It is written once per combination to the kgsim cache
folder ($KGSIM_CACHE_DIR, default ~/.cache/kgsim) under a name that hashes its source and the
sources it calls, so numba's cache=True works for it and an edit of any kernel recompiles.
"""
from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
from pathlib import Path

from kgsim.effects import Effect

_HERE = Path(__file__).resolve().parent
_MARK = "# ---- TEMPLATE ----"
_LOADED: dict[str, object] = {}


def cache_dir() -> Path:
    d = Path(os.environ.get("KGSIM_CACHE_DIR", Path.home() / ".cache" / "kgsim"))
    try:
        d.mkdir(parents=True, exist_ok=True)
        if os.access(d, os.W_OK):
            return d
    except OSError:
        pass
    import tempfile
    d = Path(tempfile.gettempdir()) / "kgsim-cache"
    d.mkdir(parents=True, exist_ok=True)
    return d


def _hooks(effects: list[Effect]) -> str:
    lines = ["from numba import njit", "from kgsim.contact.damping import beta_edem", ""]
    off = 0
    calls = {"body": [], "restitution": [], "normal": []}
    for n, e in enumerate(effects):
        mod, fn = e.kernel.__module__, e.kernel.__name__
        if hasattr(e.kernel, "py_func"):
            fn = e.kernel.py_func.__name__
        lines.append(f"from {mod} import {fn} as _k{n}")
        args = ", ".join(f"ep[{off + i}]" for i in range(len(e.params)))
        off += len(e.params)
        calls[e.kind].append((f"_k{n}", args + (", " if args else "")))
    npar = max(off, 1)
    lines += ["", "", "@njit(cache=True)", "def _load_ep(EP):",
              "    return (" + ", ".join(f"EP[{i}]" for i in range(npar)) + ",)", ""]
    lines += ["", "@njit(cache=True)", "def _hook_beta(ep, beta, e, vn0, delta, Rs, ms, wall):"]
    if calls["restitution"]:
        lines.append("    e1 = e")
        for k, a in calls["restitution"]:
            lines.append(f"    e1 = {k}({a}e1, vn0, delta, Rs, ms, wall)")
        lines.append("    if e1 != e:\n        return beta_edem(min(max(e1, 1e-6), 1.0))")
    lines += ["    return beta", ""]
    lines += ["", "@njit(cache=True)", "def _hook_normal(ep, delta, vn, Rs, Es, wall):", "    f = 0.0"]
    for k, a in calls["normal"]:
        lines.append(f"    f += {k}({a}delta, vn, Rs, Es, wall)")
    lines += ["    return f", ""]
    lines += ["", "@njit(cache=True)",
              "def _body_effects(ep, t, nb, b_pos, b_vel, b_q, b_omega, b_mass, b_force, b_torque, b_flags):"]
    if calls["body"]:
        lines += ["    for b in range(nb):", "        if b_flags[b] & 1:", "            continue",
                  "        m = b_mass[b]"]
        for k, a in calls["body"]:
            lines.append(f"        fx, fy, fz, tx, ty, tz = {k}({a}t, m, b_pos[b, 0], b_pos[b, 1], b_pos[b, 2], "
                         "b_vel[b, 0], b_vel[b, 1], b_vel[b, 2], b_omega[b, 0], b_omega[b, 1], b_omega[b, 2], "
                         "b_q[b, 0], b_q[b, 1], b_q[b, 2], b_q[b, 3])")
            lines += ["        b_force[b, 0] += fx", "        b_force[b, 1] += fy", "        b_force[b, 2] += fz",
                      "        b_torque[b, 0] += tx", "        b_torque[b, 1] += ty", "        b_torque[b, 2] += tz"]
    else:
        lines.append("    return")
    return "\n".join(lines) + "\n"


def _dependency_text(effects: list[Effect]) -> str:
    files = sorted((_HERE.parent / "contact").glob("*.py")) + [_HERE / "kernels.py", _HERE / "loop_template.py"]
    txt = "".join(p.read_text() for p in files)
    for e in effects:
        txt += inspect.getsource(sys.modules[e.kernel.__module__])
    return txt


_PARALLEL = '''

import numpy as np  # noqa: E402
from numba import prange  # noqa: E402

from kgsim.engine.kernels import drift_rotate_range, place_spheres_disp_range  # noqa: E402


@njit(cache=True, parallel=True, error_model="numpy")
def _forces_parallel(ep, ip, gp, info, b_pos, b_vel, b_omega, b_mass, b_inertia, b_force, b_torque, b_flags,
                     s_body, s_rad, s_mat, s_pos, nl_start, nl_j, nl_h, w_kin, w_mat, pl_cur, pl_wall, sp_h, pl_mask,
                     fa_type, fa_cur, fa_wall, wl_start, wl_f, wl_h, scr, pp, cbuf):
    # the contacts are computed in parallel over sphere chunks and written to cbuf (one row
    # each); _sum_contacts then adds them to the bodies in the serial loop's order, and the
    # first overlap error in sphere order is kept: the serial result, bit for bit, for any
    # thread count (no atomics, no per-thread force copies to reduce)
    nch = scr.shape[0]
    ns = s_pos.shape[0]
    cs = (ns + nch - 1) // nch
    cinfo = np.zeros((nch, 4))
    for c in prange(nch):
        _forces(ep, ip, gp, cinfo[c], min(ns, c * cs), min(ns, (c + 1) * cs), b_pos, b_vel, b_omega, b_mass,
                b_inertia, b_force, b_torque, b_flags, s_body, s_rad, s_mat, s_pos, nl_start, nl_j, nl_h, w_kin,
                w_mat, pl_cur, pl_wall, sp_h, pl_mask, fa_type, fa_cur, fa_wall, wl_start, wl_f, wl_h, scr[c], pp,
                True, cbuf)
    for c in range(nch):
        if cinfo[c, 0] != 0.0 and info[0] == 0:
            info[0], info[1], info[2], info[3] = cinfo[c, 0], cinfo[c, 1], cinfo[c, 2], cinfo[c, 3]
    _sum_contacts(s_body, nl_start, nl_j, pl_cur, wl_start, cbuf, b_force, b_torque)


@njit(cache=True, parallel=True)
def _drift_parallel(nb, dt, b_pos, b_vel, b_q, b_L, b_omega, b_inertia, b_flags):
    # a fixed number of chunks (the result does not depend on it; numba.get_num_threads here
    # would keep run_steps out of numba's cache)
    nch = 16
    cs = (nb + nch - 1) // nch
    for c in prange(nch):
        drift_rotate_range(min(nb, c * cs), min(nb, (c + 1) * cs), dt, b_pos, b_vel, b_q, b_L, b_omega,
                           b_inertia, b_flags)


@njit(cache=True, parallel=True)
def _place_parallel(ns, s_body, s_off, s_pos, b_pos, b_q, s_pos0):
    # each chunk's largest displacement, then the largest of them (a max is exact in any order)
    nch = 16
    cs = (ns + nch - 1) // nch
    m = np.zeros(nch)
    for c in prange(nch):
        m[c] = place_spheres_disp_range(min(ns, c * cs), min(ns, (c + 1) * cs), s_body, s_off, s_pos, b_pos, b_q,
                                        s_pos0)
    return m.max()


_forces_call = _forces_parallel
_drift_call = _drift_parallel
_place_call = _place_parallel
'''


def step_function(effects: list[Effect], threads: int = 1):
    """The compiled run_steps for these active effects (in this order); threads > 1 gives the
    variant whose force loop runs in parallel chunks (prange)."""
    tmpl = (_HERE / "loop_template.py").read_text()
    body = tmpl[tmpl.index(_MARK):]
    src = ('"""Generated by kgsim.engine.codegen for effects: '
           + ", ".join(e.name for e in effects) + (", threaded" if threads > 1 else "")
           + '. Do not edit."""\n' + _hooks(effects) + "\n\n" + body + (_PARALLEL if threads > 1 else ""))
    h = hashlib.sha1((src + _dependency_text(effects)).encode()).hexdigest()[:16]
    name = f"kgsim_step_{h}"
    if name in _LOADED:
        return _LOADED[name]
    path = cache_dir() / f"{name}.py"
    if not path.exists() or path.read_text() != src:
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(src)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    _LOADED[name] = mod.run_steps
    return mod.run_steps
