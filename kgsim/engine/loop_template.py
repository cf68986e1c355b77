"""Source template of the step loop. kgsim.engine.codegen copies everything below the TEMPLATE
marker into a generated module, after the hooks of the active effects, and compiles it there
(njit, cache=True), so a switched-off effect is not in the compiled code at all.

The lines above the marker make this file importable on its own (no effects: the hooks are
no-ops); they are not copied.
"""
from numba import njit


@njit(cache=True)
def _load_ep(EP):
    return (0.0,)


@njit(cache=True)
def _hook_beta(ep, beta, e, vn0, delta, Rs, ms, wall):
    return beta


@njit(cache=True)
def _hook_normal(ep, delta, vn, Rs, Es, wall):
    return 0.0


@njit(cache=True)
def _body_effects(ep, t, nb, b_pos, b_vel, b_q, b_omega, b_mass, b_force, b_torque, b_flags):
    return


# ---- TEMPLATE ----
import math  # noqa: E402

import numpy as np  # noqa: E402

from kgsim.contact.normal import effective_radius, effective_mass  # noqa: E402
from kgsim.contact.hertz_mindlin import hertz_mindlin_rt  # noqa: E402
from kgsim.contact.tangential import tangential_force  # noqa: E402
from kgsim.contact.rolling import cdt_torque, epsd_torque, epsd_stiffness, epsd_damping  # noqa: E402
from kgsim.engine.kernels import (  # noqa: E402
    IP_STEP, IP_INIT, IP_PHASE, IP_NREBUILD, IP_NPAIRS, IP_NWCAND, IP_ROLL,
    GP_DT, GP_TIME, GP_SKIN, GP_OVERLAP, GP_VMAX, GP_ETAR, GP_KEMAX,
    ERR_OVERLAP, ST_DONE, ST_GROW_PAIRS, ST_GROW_WALL, ST_HEALTH,
    half_kick, drift_rotate, update_omega, update_spheres, place_spheres_disp, update_walls, wall_point_velocity_s,
    closest_on_facet_s, max_displacement2, max_facet_displacement, build_pairs,
    build_wall_candidates, build_plane_candidates, check_bodies)


@njit(cache=True, error_model="numpy")
def _contact(ep, delta, nx, ny, nz, vrx, vry, vrz, wrx, wry, wrz, Ri, Rj, mi, mj, wall,
             Es, Gs, beta0, e_in, mu, mur, roll, eta_r, dt, h0, h1, h2, h3, h4, h5, h6, rt):
    """Hertz-Mindlin force of one contact, scalars only. n points from i to j (or the wall),
    vr = velocity of i minus velocity of j at the contact point, wr = omega_i - omega_j;
    Rj = 0 and mj = 0 for a wall. Returns the force on i, the rolling torque on i and the new
    history (tangential overlap 3, EPSD torque 3, impact speed 1)."""
    Rs = effective_radius(Ri, Rj)
    # a fixed body has mass 0 here: it acts as a wall (infinite mass)
    ms = effective_mass(mi, mj) if mi > 0.0 else mj
    vn = vrx * nx + vry * ny + vrz * nz           # > 0: approaching
    if h6 == 0.0:
        h6 = max(abs(vn), 1e-300)                 # impact normal speed (for restitution effects)
    beta = _hook_beta(ep, beta0, e_in, h6, delta, Rs, ms, wall)
    # the same coefficients the fast path uses (kgsim.contact.hertz_mindlin: EDEM's normal and
    # tangential stiffness and damping in one call; rt = sqrt(4 G*/E*) from the pair table)
    Fn, Sn, St, gn, gt = hertz_mindlin_rt(Es, Gs, beta, Rs, ms, delta, rt)
    Ftot = Fn + gn * vn + _hook_normal(ep, delta, vn, Rs, Es, wall)
    vtx, vty, vtz = vrx - vn * nx, vry - vn * ny, vrz - vn * nz
    ftx, fty, ftz, h0, h1, h2, sl = tangential_force(nx, ny, nz, vtx, vty, vtz, h0, h1, h2, St, gt, mu, Ftot, dt)
    tx = 0.0
    ty = 0.0
    tz = 0.0
    if roll == 1:
        tx, ty, tz = cdt_torque(nx, ny, nz, wrx, wry, wrz, mur, Rs, Fn)
    elif roll == 2:
        kr = epsd_stiffness(Sn, mur, Rs)
        # Ai et al. 2011: 1/I_r = 1/(I_i + m_i r_i^2) + 1/(I_j + m_j r_j^2); here I + m r^2 of a
        # sphere of the contact radius with the body's mass (7/5 m r^2), a wall counts as infinite
        Ir = 1.0 / ((1.0 / (1.4 * mi * Ri * Ri) if mi > 0.0 else 0.0) + (1.0 / (1.4 * mj * Rj * Rj) if mj > 0.0 else 0.0))
        tx, ty, tz, h3, h4, h5 = epsd_torque(nx, ny, nz, wrx, wry, wrz, h3, h4, h5, kr,
                                             epsd_damping(eta_r, kr, Ir), mur, Rs, Fn, dt)
    return (-Ftot * nx + ftx, -Ftot * ny + fty, -Ftot * nz + ftz, tx, ty, tz, h0, h1, h2, h3, h4, h5, h6)


@njit(cache=True, error_model="numpy")
def _forces(ep, ip, gp, info, i0, i1, b_pos, b_vel, b_omega, b_mass, b_inertia, b_force, b_torque, b_flags,
            s_body, s_rad, s_mat, s_pos, nl_start, nl_j, nl_h,
            w_kin, w_mat, pl_cur, pl_wall, sp_h, pl_mask, fa_type, fa_cur, fa_wall, wl_start, wl_f, wl_h, scr, pp,
            rec, cbuf):
    """Contact forces of spheres i0..i1-1 (and their partners), added to b_force/b_torque; or,
    with rec, written to cbuf instead, one row per pair, sphere-plane and facet candidate
    (flag, force on i, torque on i, torque on j), for _sum_contacts to add in this order."""
    t = gp[GP_TIME]
    # every index below is unsigned (U): numba indexes with a signed integer through a
    # negative-index fix-up (a sign test, the axis length loaded, an add) per array and axis,
    # which in this loop of some thirty arrays also costs registers; the same elements are read
    U = np.uint64
    P0 = U(nl_j.shape[0])                    # cbuf rows: pairs, then sphere x plane, then facets
    W0 = P0 + U(s_pos.shape[0]) * U(pl_cur.shape[0])
    dt = gp[GP_DT]
    roll = ip[IP_ROLL]
    eta_r = gp[GP_ETAR]
    ofrac = gp[GP_OVERLAP]
    for i in range(U(i0), U(i1)):
        xi, yi, zi, Ri, bi = s_pos[i, 0], s_pos[i, 1], s_pos[i, 2], s_rad[i], U(s_body[i])
        mi = b_mass[bi]
        # sphere-sphere
        for k in range(U(nl_start[i]), U(nl_start[i + U(1)])):
            j = U(nl_j[k])
            dx = s_pos[j, 0] - xi
            dy = s_pos[j, 1] - yi
            dz = s_pos[j, 2] - zi
            Rj = s_rad[j]
            rs = Ri + Rj
            d2 = dx * dx + dy * dy + dz * dz
            if d2 >= rs * rs:
                if nl_h[k, 6] != 0.0:   # slot 6 (impact speed) is > 0 in every contact
                    for h in range(nl_h.shape[1]):
                        nl_h[k, h] = 0.0
                if rec:
                    cbuf[k, 0] = 0.0
                continue
            d = math.sqrt(d2)
            delta = rs - d
            if delta > ofrac * min(Ri, Rj) and info[0] == 0:
                info[0], info[1], info[2], info[3] = ERR_OVERLAP, ip[IP_STEP], bi, delta / min(Ri, Rj)
            nx, ny, nz = dx / d, dy / d, dz / d
            a = Ri - 0.5 * delta
            cx, cy, cz = xi + a * nx, yi + a * ny, zi + a * nz
            bj = U(s_body[j])
            rix, riy, riz = cx - b_pos[bi, 0], cy - b_pos[bi, 1], cz - b_pos[bi, 2]
            rjx, rjy, rjz = cx - b_pos[bj, 0], cy - b_pos[bj, 1], cz - b_pos[bj, 2]
            wix, wiy, wiz = b_omega[bi, 0], b_omega[bi, 1], b_omega[bi, 2]
            wjx, wjy, wjz = b_omega[bj, 0], b_omega[bj, 1], b_omega[bj, 2]
            vrx = (b_vel[bi, 0] + wiy * riz - wiz * riy) - (b_vel[bj, 0] + wjy * rjz - wjz * rjy)
            vry = (b_vel[bi, 1] + wiz * rix - wix * riz) - (b_vel[bj, 1] + wjz * rjx - wjx * rjz)
            vrz = (b_vel[bi, 2] + wix * riy - wiy * rix) - (b_vel[bj, 2] + wjx * rjy - wjy * rjx)
            mi_, mj_ = U(s_mat[i]), U(s_mat[j])
            mbi = 0.0 if b_flags[bi] & 1 else mi
            mbj = 0.0 if b_flags[bj] & 1 else b_mass[bj]
            (Fx, Fy, Fz, tx, ty, tz, nl_h[k, 0], nl_h[k, 1], nl_h[k, 2], nl_h[k, 3], nl_h[k, 4], nl_h[k, 5],
             nl_h[k, 6]) = _contact(ep, delta, nx, ny, nz, vrx, vry, vrz, wix - wjx, wiy - wjy, wiz - wjz,
                                    Ri, Rj, mbi, mbj, 0, pp[mi_, mj_, 0], pp[mi_, mj_, 1], pp[mi_, mj_, 2],
                                    pp[mi_, mj_, 5], pp[mi_, mj_, 3], pp[mi_, mj_, 4], roll, eta_r, dt,
                                    nl_h[k, 0], nl_h[k, 1], nl_h[k, 2], nl_h[k, 3], nl_h[k, 4], nl_h[k, 5], nl_h[k, 6],
                                    pp[mi_, mj_, 6])
            if rec:
                cbuf[k, 0], cbuf[k, 1], cbuf[k, 2], cbuf[k, 3] = 1.0, Fx, Fy, Fz
                cbuf[k, 4] = riy * Fz - riz * Fy + tx
                cbuf[k, 5] = riz * Fx - rix * Fz + ty
                cbuf[k, 6] = rix * Fy - riy * Fx + tz
                cbuf[k, 7] = rjy * Fz - rjz * Fy + tx
                cbuf[k, 8] = rjz * Fx - rjx * Fz + ty
                cbuf[k, 9] = rjx * Fy - rjy * Fx + tz
                continue
            b_force[bi, 0] += Fx
            b_force[bi, 1] += Fy
            b_force[bi, 2] += Fz
            b_torque[bi, 0] += riy * Fz - riz * Fy + tx
            b_torque[bi, 1] += riz * Fx - rix * Fz + ty
            b_torque[bi, 2] += rix * Fy - riy * Fx + tz
            b_force[bj, 0] -= Fx
            b_force[bj, 1] -= Fy
            b_force[bj, 2] -= Fz
            b_torque[bj, 0] -= rjy * Fz - rjz * Fy + tx
            b_torque[bj, 1] -= rjz * Fx - rjx * Fz + ty
            b_torque[bj, 2] -= rjx * Fy - rjy * Fx + tz
        # infinite planes (one-sided: the normal points into the particle side). Walls and
        # facets work on scalars only: _wall_contact/_add_wall_force/wall_point_velocity take
        # arrays, and an array-argument call costs ~60 ns (NUMBA_NOTES pitfall 1), several per
        # wall contact, while a settled bed has a floor contact for most spheres. The arithmetic
        # is theirs, operation for operation (bit-identical results).
        bpx, bpy, bpz = b_pos[bi, 0], b_pos[bi, 1], b_pos[bi, 2]
        bvx, bvy, bvz = b_vel[bi, 0], b_vel[bi, 1], b_vel[bi, 2]
        wix, wiy, wiz = b_omega[bi, 0], b_omega[bi, 1], b_omega[bi, 2]
        smi = U(s_mat[i])
        msk = pl_mask[i]
        npl = pl_cur.shape[0]
        for p in range(npl):
            rp = P0 + i * U(npl) + U(p)
            if rec:
                cbuf[rp, 0] = 0.0
            elif npl <= 63 and (msk >> p) == 0:
                break        # no candidate left for this sphere (most spheres have none)
            if p < 63 and (msk >> p) & 1 == 0:
                continue     # out of reach until the next rebuild (build_plane_candidates)
            d = (xi - pl_cur[p, 0]) * pl_cur[p, 3] + (yi - pl_cur[p, 1]) * pl_cur[p, 4] + (zi - pl_cur[p, 2]) * pl_cur[p, 5]
            if d >= Ri or d <= -Ri:
                if sp_h[i, p, 6] != 0.0:   # slot 6 (impact speed) is > 0 in every contact
                    for h in range(sp_h.shape[2]):
                        sp_h[i, p, h] = 0.0
                continue
            delta = Ri - d
            if delta > ofrac * Ri and info[0] == 0:
                info[0], info[1], info[2], info[3] = ERR_OVERLAP, ip[IP_STEP], bi, delta / Ri
            nx, ny, nz = -pl_cur[p, 3], -pl_cur[p, 4], -pl_cur[p, 5]
            a = Ri - 0.5 * delta
            cx, cy, cz = xi + a * nx, yi + a * ny, zi + a * nz
            w = U(pl_wall[p])
            vx, vy, vz, wx, wy, wz = wall_point_velocity_s(
                t, w_kin[w, 0], w_kin[w, 1], w_kin[w, 2], w_kin[w, 3], w_kin[w, 4], w_kin[w, 5], w_kin[w, 6],
                w_kin[w, 7], w_kin[w, 8], w_kin[w, 9], w_kin[w, 10], w_kin[w, 11], cx, cy, cz)
            rix, riy, riz = cx - bpx, cy - bpy, cz - bpz
            vrx = bvx + wiy * riz - wiz * riy - vx
            vry = bvy + wiz * rix - wix * riz - vy
            vrz = bvz + wix * riy - wiy * rix - vz
            mb = U(w_mat[w])
            (Fx, Fy, Fz, tx, ty, tz, sp_h[i, p, 0], sp_h[i, p, 1], sp_h[i, p, 2], sp_h[i, p, 3], sp_h[i, p, 4],
             sp_h[i, p, 5], sp_h[i, p, 6]) = _contact(
                ep, delta, nx, ny, nz, vrx, vry, vrz, wix - wx, wiy - wy, wiz - wz, Ri, 0.0, mi, 0.0, 1,
                pp[smi, mb, 0], pp[smi, mb, 1], pp[smi, mb, 2], pp[smi, mb, 5], pp[smi, mb, 3], pp[smi, mb, 4],
                roll, eta_r, dt, sp_h[i, p, 0], sp_h[i, p, 1], sp_h[i, p, 2],
                sp_h[i, p, 3], sp_h[i, p, 4], sp_h[i, p, 5], sp_h[i, p, 6], pp[smi, mb, 6])
            if rec:
                cbuf[rp, 0], cbuf[rp, 1], cbuf[rp, 2], cbuf[rp, 3] = 1.0, Fx, Fy, Fz
                cbuf[rp, 4] = riy * Fz - riz * Fy + tx
                cbuf[rp, 5] = riz * Fx - rix * Fz + ty
                cbuf[rp, 6] = rix * Fy - riy * Fx + tz
                continue
            b_force[bi, 0] += Fx
            b_force[bi, 1] += Fy
            b_force[bi, 2] += Fz
            b_torque[bi, 0] += riy * Fz - riz * Fy + tx
            b_torque[bi, 1] += riz * Fx - rix * Fz + ty
            b_torque[bi, 2] += rix * Fy - riy * Fx + tz
        # facets (triangles, rectangles): two-sided; an edge/vertex contact that repeats the
        # normal of another contact with the same wall (a mesh seam) is dropped
        k0 = U(wl_start[i])
        k1 = U(wl_start[i + U(1)])
        for k in range(k0, k1):
            f = U(wl_f[k])
            r = k - k0
            # the distance to the facet's plane bounds the distance to the facet from below:
            # farther than Ri from the plane (with a margin for round-off) is no contact, the
            # closest-point test below would say so too
            dpl = (xi - fa_cur[f, 0]) * fa_cur[f, 9] + (yi - fa_cur[f, 1]) * fa_cur[f, 10] + (zi - fa_cur[f, 2]) * fa_cur[f, 11]
            if abs(dpl) > Ri * (1.0 + 1e-9):
                scr[r, 0] = 0.0
                continue
            qx, qy, qz, reg = closest_on_facet_s(fa_type[f], fa_cur[f, 0], fa_cur[f, 1], fa_cur[f, 2], fa_cur[f, 3],
                                                 fa_cur[f, 4], fa_cur[f, 5], fa_cur[f, 6], fa_cur[f, 7],
                                                 fa_cur[f, 8], xi, yi, zi)
            dx, dy, dz = qx - xi, qy - yi, qz - zi
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            scr[r, 0] = 0.0
            if d < Ri and d > 1e-12 * Ri:
                scr[r, 0] = 1.0 + reg
                scr[r, 1], scr[r, 2], scr[r, 3], scr[r, 4] = Ri - d, dx / d, dy / d, dz / d
        for k in range(k0, k1):
            r = k - k0
            if scr[r, 0] == 2.0:
                w = fa_wall[U(wl_f[k])]
                for k2 in range(k0, k1):
                    r2 = k2 - k0
                    if k2 != k and scr[r2, 0] > 0.0 and fa_wall[U(wl_f[k2])] == w and (scr[r2, 0] == 1.0 or k2 < k):
                        if scr[r, 2] * scr[r2, 2] + scr[r, 3] * scr[r2, 3] + scr[r, 4] * scr[r2, 4] > 1.0 - 1e-6:
                            scr[r, 0] = 0.0
                            break
        for k in range(k0, k1):
            r = k - k0
            if scr[r, 0] == 0.0:
                if wl_h[k, 6] != 0.0:
                    for h in range(wl_h.shape[1]):
                        wl_h[k, h] = 0.0
                if rec:
                    cbuf[W0 + k, 0] = 0.0
                continue
            delta = scr[r, 1]
            if delta > ofrac * Ri and info[0] == 0:
                info[0], info[1], info[2], info[3] = ERR_OVERLAP, ip[IP_STEP], bi, delta / Ri
            nx, ny, nz = scr[r, 2], scr[r, 3], scr[r, 4]
            a = Ri - 0.5 * delta
            cx, cy, cz = xi + a * nx, yi + a * ny, zi + a * nz
            w = U(fa_wall[U(wl_f[k])])
            vx, vy, vz, wx, wy, wz = wall_point_velocity_s(
                t, w_kin[w, 0], w_kin[w, 1], w_kin[w, 2], w_kin[w, 3], w_kin[w, 4], w_kin[w, 5], w_kin[w, 6],
                w_kin[w, 7], w_kin[w, 8], w_kin[w, 9], w_kin[w, 10], w_kin[w, 11], cx, cy, cz)
            rix, riy, riz = cx - bpx, cy - bpy, cz - bpz
            vrx = bvx + wiy * riz - wiz * riy - vx
            vry = bvy + wiz * rix - wix * riz - vy
            vrz = bvz + wix * riy - wiy * rix - vz
            mb = U(w_mat[w])
            (Fx, Fy, Fz, tx, ty, tz, wl_h[k, 0], wl_h[k, 1], wl_h[k, 2], wl_h[k, 3], wl_h[k, 4],
             wl_h[k, 5], wl_h[k, 6]) = _contact(
                ep, delta, nx, ny, nz, vrx, vry, vrz, wix - wx, wiy - wy, wiz - wz, Ri, 0.0, mi, 0.0, 1,
                pp[smi, mb, 0], pp[smi, mb, 1], pp[smi, mb, 2], pp[smi, mb, 5], pp[smi, mb, 3], pp[smi, mb, 4],
                roll, eta_r, dt, wl_h[k, 0], wl_h[k, 1], wl_h[k, 2],
                wl_h[k, 3], wl_h[k, 4], wl_h[k, 5], wl_h[k, 6], pp[smi, mb, 6])
            if rec:
                rw = W0 + k
                cbuf[rw, 0], cbuf[rw, 1], cbuf[rw, 2], cbuf[rw, 3] = 1.0, Fx, Fy, Fz
                cbuf[rw, 4] = riy * Fz - riz * Fy + tx
                cbuf[rw, 5] = riz * Fx - rix * Fz + ty
                cbuf[rw, 6] = rix * Fy - riy * Fx + tz
                continue
            b_force[bi, 0] += Fx
            b_force[bi, 1] += Fy
            b_force[bi, 2] += Fz
            b_torque[bi, 0] += riy * Fz - riz * Fy + tx
            b_torque[bi, 1] += riz * Fx - rix * Fz + ty
            b_torque[bi, 2] += rix * Fy - riy * Fx + tz


@njit(cache=True, error_model="numpy")
def _forces_serial(ep, ip, gp, info, b_pos, b_vel, b_omega, b_mass, b_inertia, b_force, b_torque, b_flags,
                   s_body, s_rad, s_mat, s_pos, nl_start, nl_j, nl_h, w_kin, w_mat, pl_cur, pl_wall, sp_h, pl_mask,
                   fa_type, fa_cur, fa_wall, wl_start, wl_f, wl_h, scr, pp, cbuf):
    _forces(ep, ip, gp, info, 0, s_pos.shape[0], b_pos, b_vel, b_omega, b_mass, b_inertia, b_force, b_torque,
            b_flags, s_body, s_rad, s_mat, s_pos, nl_start, nl_j, nl_h, w_kin, w_mat, pl_cur, pl_wall, sp_h, pl_mask,
            fa_type, fa_cur, fa_wall, wl_start, wl_f, wl_h, scr[0], pp, False, cbuf)


@njit(cache=True, error_model="numpy")
def _sum_contacts(s_body, nl_start, nl_j, pl_cur, wl_start, cbuf, b_force, b_torque):
    """Add the contacts that _forces wrote to cbuf (rec) to the bodies, in the order the serial
    loop adds them (sphere by sphere: its pairs, planes, facets): each body's sums see the same
    terms in the same order, so the threaded force loop gives the serial result bit for bit."""
    ns = s_body.shape[0]
    npl = pl_cur.shape[0]
    P0 = nl_j.shape[0]
    W0 = P0 + ns * npl
    for i in range(ns):
        bi = s_body[i]
        for k in range(nl_start[i], nl_start[i + 1]):
            if cbuf[k, 0] != 0.0:
                bj = s_body[nl_j[k]]
                b_force[bi, 0] += cbuf[k, 1]
                b_force[bi, 1] += cbuf[k, 2]
                b_force[bi, 2] += cbuf[k, 3]
                b_torque[bi, 0] += cbuf[k, 4]
                b_torque[bi, 1] += cbuf[k, 5]
                b_torque[bi, 2] += cbuf[k, 6]
                b_force[bj, 0] -= cbuf[k, 1]
                b_force[bj, 1] -= cbuf[k, 2]
                b_force[bj, 2] -= cbuf[k, 3]
                b_torque[bj, 0] -= cbuf[k, 7]
                b_torque[bj, 1] -= cbuf[k, 8]
                b_torque[bj, 2] -= cbuf[k, 9]
        for r in range(P0 + i * npl, P0 + (i + 1) * npl):
            if cbuf[r, 0] != 0.0:
                b_force[bi, 0] += cbuf[r, 1]
                b_force[bi, 1] += cbuf[r, 2]
                b_force[bi, 2] += cbuf[r, 3]
                b_torque[bi, 0] += cbuf[r, 4]
                b_torque[bi, 1] += cbuf[r, 5]
                b_torque[bi, 2] += cbuf[r, 6]
        for r in range(W0 + wl_start[i], W0 + wl_start[i + 1]):
            if cbuf[r, 0] != 0.0:
                b_force[bi, 0] += cbuf[r, 1]
                b_force[bi, 1] += cbuf[r, 2]
                b_force[bi, 2] += cbuf[r, 3]
                b_torque[bi, 0] += cbuf[r, 4]
                b_torque[bi, 1] += cbuf[r, 5]
                b_torque[bi, 2] += cbuf[r, 6]


_forces_call = _forces_serial   # the threaded variant rebinds these three (kgsim.engine.codegen)
_drift_call = drift_rotate
_place_call = place_spheres_disp


@njit(cache=True, error_model="numpy")
def _rebuild_if_needed(ip, gp, s_pos, s_rad, s_body, s_pos0, cell_head, cell_next,
                       nl_start, nl_j, nl_h, o_start, o_j, o_h, fa_type, fa_cur, fa_build, fa_wall,
                       wl_start, wl_f, wl_h, ow_start, ow_f, ow_h, scr, pl_cur, pl_wall, w_kin, sp_h, pl_mask,
                       force, ds2):
    """ds2: max_displacement2 of the centres if the caller has it (place_spheres_disp), or < 0."""
    ns = s_pos.shape[0]
    skin = gp[GP_SKIN]
    if ds2 < 0.0:
        ds2 = max_displacement2(ns, s_pos, s_pos0)
    ds = math.sqrt(ds2)
    df = max_facet_displacement(fa_type, fa_cur, fa_build)
    # a contact cannot be missed while 2 max|dx_sphere| < skin and max|dx_s| + max|dx_facet| < skin
    if not force and 2.0 * ds < skin and ds + df < skin:
        return ST_DONE
    n = build_pairs(ns, s_pos, s_rad, s_body, skin, cell_head, cell_next, nl_start, nl_j, nl_h, o_start, o_j, o_h)
    if n < 0:
        ip[IP_NPAIRS] = -n
        return ST_GROW_PAIRS
    m = build_wall_candidates(ns, s_pos, s_rad, skin, fa_type, fa_cur, fa_wall, wl_start, wl_f, wl_h, ow_start, ow_f,
                              ow_h, scr[0])
    if m < 0:
        ip[IP_NWCAND] = -m
        return ST_GROW_WALL
    build_plane_candidates(ns, s_pos, s_rad, skin, pl_cur, pl_wall, w_kin, sp_h, pl_mask)
    ip[IP_NPAIRS] = n
    ip[IP_NWCAND] = m
    ip[IP_NREBUILD] += 1
    for i in range(ns):
        s_pos0[i, 0], s_pos0[i, 1], s_pos0[i, 2] = s_pos[i, 0], s_pos[i, 1], s_pos[i, 2]
    for f in range(fa_cur.shape[0]):
        for c in range(12):
            fa_build[f, c] = fa_cur[f, c]
    return ST_DONE


@njit(cache=True, error_model="numpy")
def run_steps(nsteps, EP, ip, gp, info,
              b_pos, b_q, b_vel, b_L, b_omega, b_mass, b_inertia, b_force, b_torque, b_flags,
              s_body, s_off, s_rad, s_mat, s_pos, s_vel, s_pos0,
              nl_start, nl_j, nl_h, o_start, o_j, o_h, cell_head, cell_next,
              w_kin, w_mat, pl_ref, pl_cur, pl_wall, sp_h, pl_mask,
              fa_type, fa_ref, fa_cur, fa_build, fa_wall, wl_start, wl_f, wl_h, ow_start, ow_f, ow_h, scr, pp,
              cbuf):
    """Advance nsteps steps of velocity Verlet. Returns (status, steps done); status ST_GROW_*
    asks the caller to enlarge a list and call again (the interrupted step resumes)."""
    ep = _load_ep(EP)
    nb = b_pos.shape[0]
    ns = s_pos.shape[0]
    dt = gp[GP_DT]
    if ip[IP_INIT] == 0:
        update_walls(gp[GP_TIME], w_kin, pl_ref, pl_cur, pl_wall, fa_type, fa_ref, fa_cur, fa_wall)
        update_spheres(ns, s_body, s_off, s_pos, s_vel, b_pos, b_q, b_vel, b_omega)
        st = _rebuild_if_needed(ip, gp, s_pos, s_rad, s_body, s_pos0, cell_head, cell_next, nl_start, nl_j, nl_h,
                                o_start, o_j, o_h, fa_type, fa_cur, fa_build, fa_wall, wl_start, wl_f, wl_h,
                                ow_start, ow_f, ow_h, scr, pl_cur, pl_wall, w_kin, sp_h, pl_mask, True, -1.0)
        if st != ST_DONE:
            return st, 0
        b_force[:, :] = 0.0
        b_torque[:, :] = 0.0
        _forces_call(ep, ip, gp, info, b_pos, b_vel, b_omega, b_mass, b_inertia, b_force, b_torque, b_flags,
                     s_body, s_rad, s_mat, s_pos, nl_start, nl_j, nl_h,
                     w_kin, w_mat, pl_cur, pl_wall, sp_h, pl_mask, fa_type, fa_cur, fa_wall, wl_start, wl_f, wl_h, scr,
                     pp, cbuf)
        _body_effects(ep, gp[GP_TIME], nb, b_pos, b_vel, b_q, b_omega, b_mass, b_force, b_torque, b_flags)
        ip[IP_INIT] = 1
    done = 0
    ds2 = -1.0      # a call that resumes an interrupted step measures the displacement itself
    while done < nsteps:
        if ip[IP_PHASE] == 0:
            half_kick(nb, dt, b_vel, b_L, b_force, b_torque, b_mass, b_flags)
            _drift_call(nb, dt, b_pos, b_vel, b_q, b_L, b_omega, b_inertia, b_flags)
            # time index: state at step s is at time s*dt (no accumulated round-off)
            gp[GP_TIME] = (ip[IP_STEP] + 1) * dt
            # static walls are placed at this call's first step (one may have been added since)
            update_walls(gp[GP_TIME], w_kin, pl_ref, pl_cur, pl_wall, fa_type, fa_ref, fa_cur, fa_wall, done > 0)
            ds2 = _place_call(ns, s_body, s_off, s_pos, b_pos, b_q, s_pos0)
            ip[IP_PHASE] = 1
        st = _rebuild_if_needed(ip, gp, s_pos, s_rad, s_body, s_pos0, cell_head, cell_next, nl_start, nl_j, nl_h,
                                o_start, o_j, o_h, fa_type, fa_cur, fa_build, fa_wall, wl_start, wl_f, wl_h,
                                ow_start, ow_f, ow_h, scr, pl_cur, pl_wall, w_kin, sp_h, pl_mask, False, ds2)
        if st != ST_DONE:
            return st, done
        b_force[:, :] = 0.0
        b_torque[:, :] = 0.0
        _forces_call(ep, ip, gp, info, b_pos, b_vel, b_omega, b_mass, b_inertia, b_force, b_torque, b_flags,
                     s_body, s_rad, s_mat, s_pos, nl_start, nl_j, nl_h,
                     w_kin, w_mat, pl_cur, pl_wall, sp_h, pl_mask, fa_type, fa_cur, fa_wall, wl_start, wl_f, wl_h, scr,
                     pp, cbuf)
        _body_effects(ep, gp[GP_TIME], nb, b_pos, b_vel, b_q, b_omega, b_mass, b_force, b_torque, b_flags)
        half_kick(nb, dt, b_vel, b_L, b_force, b_torque, b_mass, b_flags)
        # omega from the full-step L, consistent with the full-step velocities
        update_omega(nb, b_q, b_L, b_omega, b_inertia, b_flags)
        ip[IP_PHASE] = 0
        ip[IP_STEP] += 1
        done += 1
        if info[0] != 0:
            return ST_HEALTH, done
        if check_bodies(nb, b_pos, b_vel, b_L, b_mass, gp[GP_VMAX], gp[GP_KEMAX], info, ip[IP_STEP]):
            return ST_HEALTH, done
    return ST_DONE, done
