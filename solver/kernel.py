"""The wave-method time loop (numba, ``cache=True``). Plain SI arrays in, no Python inside.

One step t_n -> t_{n+1} (wave-method.md §2-§5):

1. every shaft end reads the wave arriving at t_{n+1} from the other end's history
   (delay tau = l/a, linear interpolation between steps); it acts on its body as a radiation
   damper Z plus a known forcing 2 Z w_in, and its end damping eta as the increment
   eta Z [(w+ - w) - 2 (w_in+ - w_in)];
2. every cluster (bodies tied by massless elements) is advanced with the trapezoidal rule,
   Newton on the cluster's new speeds with an analytic Jacobian; clusters are independent
   within a step because the waves decouple them;
3. every shaft end emits its departing wave u_out = omega - w_in into its delay line.

Body residual (free body i, trapezoid, h = dt):
    (I(theta_bar) + sum eta Z)(w+ - w) - 2 sum eta Z (w_in+ - w_in) - h/2 (R_n + R_{n+1}) = 0
    R = M(t, theta, w) - d w - 1/2 I'(theta) w^2 - sum Z (w - 2 w_in) + sum of element torques
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# status codes returned by advance()
OK, NEWTON_FAILED, NOT_FINITE = 0, 1, 2
NEWTON_TOL = 1e-12
NEWTON_MAXITER = 60

# energy accumulator slots (acc_e) and output energy columns
E_WORK, E_DAMP_BODY, E_DAMP_ELEM, E_PARAM, E_ETA = 0, 1, 2, 3, 4
ENERGY_COLUMNS = ("work", "kinetic", "shaft", "elastic", "dissipated_bodies",
                  "dissipated_elements", "parametric", "end_damping")


@njit(cache=True, inline="always")
def _read(buf, off, blen, pos):
    """Delay-line value at fractional step index pos (linear interpolation)."""
    i0 = math.floor(pos)
    mu = pos - i0
    x0 = buf[off + (i0 % blen)]
    if mu == 0.0:
        return x0
    return (1.0 - mu) * x0 + mu * buf[off + ((i0 + 1) % blen)]


@njit(cache=True, inline="always")
def _table(tab_t, tab_v, off, n, t, default):
    """Piecewise-linear table, constant outside; `default` when empty."""
    if n == 0:
        return default
    if t <= tab_t[off]:
        return tab_v[off]
    last = off + n - 1
    if t >= tab_t[last]:
        return tab_v[last]
    lo = off
    hi = last
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if tab_t[mid] <= t:
            lo = mid
        else:
            hi = mid
    w = (t - tab_t[lo]) / (tab_t[hi] - tab_t[lo])
    return tab_v[lo] + w * (tab_v[hi] - tab_v[lo])


@njit(cache=True, inline="always")
def crank_terms(crank, i, th):
    """(I_rec, I_rec') of body i's slider-crank at angle th (0, 0 without crank)."""
    if crank[i, 3] == 0.0:
        return 0.0, 0.0
    mr2 = crank[i, 0]
    lam = crank[i, 1]
    phi = th + crank[i, 2]
    s = math.sin(phi)
    c = math.cos(phi)
    q = math.sqrt(1.0 - lam * lam * s * s)
    f = s + lam * s * c / q
    df = c + lam * (math.cos(2.0 * phi) / q + lam * lam * s * s * c * c / (q * q * q))
    return mr2 * f * f, 2.0 * mr2 * f * df


@njit(cache=True)
def body_torque(i, t, th, w, h, tq_code, tq_par, tq_tab_off, tq_tab_n, tab_t, tab_v,
                tq_harm_off, tq_harm_n, harm_q, harm_a, body_tq_ptr, body_tq_idx):
    """External torque on body i and its derivative with respect to the new speed."""
    m = 0.0
    dm = 0.0
    for p in range(body_tq_ptr[i], body_tq_ptr[i + 1]):
        k = body_tq_idx[p]
        code = tq_code[k]
        if code == 0:  # constant
            m += tq_par[k, 0]
        elif code == 1:  # table
            m += _table(tab_t, tab_v, tq_tab_off[k], tq_tab_n[k], t, 0.0)
        elif code == 2:  # drag
            c0 = tq_par[k, 0]
            c2 = tq_par[k, 1]
            vs = tq_par[k, 2]
            th_ = math.tanh(w / vs)
            m -= c0 * th_ + c2 * w * abs(w)
            dm -= c0 * (1.0 - th_ * th_) / vs + 2.0 * c2 * abs(w)
        elif code == 3:  # motor
            f = _table(tab_t, tab_v, tq_tab_off[k], tq_tab_n[k], t, 1.0)
            tq = tq_par[k, 0]
            wb = tq_par[k, 1]
            rip = 1.0 + tq_par[k, 2] * math.sin(2.0 * math.pi * tq_par[k, 3] * t)
            aw = abs(w)
            if aw <= wb:
                m += f * tq * rip
            else:
                m += f * tq * wb / aw * rip
                dm -= f * tq * wb / (aw * w) * rip
        else:  # engine
            f = _table(tab_t, tab_v, tq_tab_off[k], tq_tab_n[k], t, 1.0)
            mean = tq_par[k, 0]
            phase = tq_par[k, 1]
            s = 1.0
            ds = 0.0
            for q in range(tq_harm_off[k], tq_harm_off[k] + tq_harm_n[k]):
                arg = harm_q[q] * (th - phase)
                s += harm_a[q] * math.sin(arg)
                ds += harm_a[q] * harm_q[q] * math.cos(arg)
            m += f * mean * s
            dm += f * mean * ds * 0.5 * h  # d theta+ / d omega+ = h/2
    return m, dm


@njit(cache=True)
def element_force(code, par, ta, tb, wa, wb):
    """Force law of a massless element.

    Returns (F, F_elastic, dF/ddelta, dF/ddelta_dot, g_a, g_b, V, dV/dtheta_a, contact):
    the kinematics delta = g(theta_a) - g_b theta_b with g_a = dg/dtheta_a; the torque on a
    is -g_a F and on b +g_b F. V is the elastic energy, dV/dtheta_a its explicit change with
    theta_a (mesh stiffness variation), contact the flank in contact (gears).
    """
    if code == 0:  # linear spring-damper
        k = par[0]
        c = par[1]
        d = ta - tb
        v = wa - wb
        return k * d + c * v, k * d, k, c, 1.0, 1.0, 0.5 * k * d * d, 0.0, 1
    if code == 1:  # progressive coupling
        k = par[0]
        c = par[1]
        dr = par[2]
        d = ta - tb
        v = wa - wb
        x = d / dr
        fe = k * d * (1.0 + x * x)
        ve = k * (0.5 * d * d + 0.25 * d * d * x * x)
        return fe + c * v, fe, k * (1.0 + 3.0 * x * x), c, 1.0, 1.0, ve, 0.0, 1
    if code == 2:  # elastic coupling with dry friction (tanh-regularised)
        k = par[0]
        c = par[1]
        tf = par[2]
        vs = par[3]
        d = ta - tb
        v = wa - wb
        th_ = math.tanh(v / vs)
        fe = k * d
        return (fe + c * v + tf * th_, fe, k, c + tf * (1.0 - th_ * th_) / vs, 1.0, 1.0,
                0.5 * k * d * d, 0.0, 1)
    if code == 3:  # gear mesh with backlash
        k0 = par[0]
        eps = par[1]
        z = par[2]
        ph = par[3]
        half = 0.5 * par[4]
        c = par[5]
        ra = par[6]
        rb = par[7]
        arg = z * ta + ph
        k = k0 * (1.0 + eps * math.cos(arg))
        dk = -k0 * eps * z * math.sin(arg)
        d = ra * ta - rb * tb
        v = ra * wa - rb * wb
        if half == 0.0:  # double-flank contact: linear
            ct = 1 if d > 0.0 else (-1 if d < 0.0 else 0)
            return k * d + c * v, k * d, k, c, ra, rb, 0.5 * k * d * d, 0.5 * dk * d * d, ct
        if d > half:
            p = d - half
            ct = 1
        elif d < -half:
            p = d + half
            ct = -1
        else:
            return 0.0, 0.0, 0.0, 0.0, ra, rb, 0.0, 0.0, 0
        fe = k * p
        fd = c * v
        lim = abs(fe)
        if fd > lim:  # damping limited: never tensile, continuous at impact
            return fe + lim, fe, 2.0 * k if fe > 0 else 0.0, 0.0, ra, rb, 0.5 * k * p * p, 0.5 * dk * p * p, ct
        if fd < -lim:
            return fe - lim, fe, 0.0 if fe > 0 else 2.0 * k, 0.0, ra, rb, 0.5 * k * p * p, 0.5 * dk * p * p, ct
        return fe + fd, fe, k, c, ra, rb, 0.5 * k * p * p, 0.5 * dk * p * p, ct
    # Cardan joint followed by a torsional flexibility
    a = par[0]
    k = par[1]
    c = par[2]
    ca = math.cos(a)
    s = math.sin(ta)
    co = math.cos(ta)
    psi = math.atan2(s * co * (1.0 - ca), ca * co * co + s * s)
    ga = ca / (1.0 - (1.0 - ca * ca) * co * co)
    d = ta + psi - tb
    v = ga * wa - wb
    return k * d + c * v, k * d, k, c, ga, 1.0, 0.5 * k * d * d, 0.0, 1


@njit(cache=True)
def _solve_inplace(jac, rhs, m):
    """Solve jac x = rhs (m x m, partial pivoting); rhs is overwritten with x."""
    if m == 1:
        rhs[0] = rhs[0] / jac[0, 0]
        return
    if m == 2:
        a = jac[0, 0]
        b = jac[0, 1]
        c = jac[1, 0]
        d = jac[1, 1]
        det = a * d - b * c
        x0 = (d * rhs[0] - b * rhs[1]) / det
        x1 = (a * rhs[1] - c * rhs[0]) / det
        rhs[0] = x0
        rhs[1] = x1
        return
    for col in range(m):
        piv = col
        best = abs(jac[col, col])
        for r in range(col + 1, m):
            if abs(jac[r, col]) > best:
                best = abs(jac[r, col])
                piv = r
        if piv != col:
            for cc in range(m):
                tmp = jac[col, cc]
                jac[col, cc] = jac[piv, cc]
                jac[piv, cc] = tmp
            tmp = rhs[col]
            rhs[col] = rhs[piv]
            rhs[piv] = tmp
        for r in range(col + 1, m):
            f = jac[r, col] / jac[col, col]
            if f != 0.0:
                for cc in range(col, m):
                    jac[r, cc] -= f * jac[col, cc]
                rhs[r] -= f * rhs[col]
    for r in range(m - 1, -1, -1):
        s = rhs[r]
        for cc in range(r + 1, m):
            s -= jac[r, cc] * rhs[cc]
        rhs[r] = s / jac[r, r]


@njit(cache=True)
def _eval_cluster(c, t1, h, wnew, theta, omega, rlast, zw2, etaf, resid, jac, rnew, mnew,
                  el_f, el_fe, el_ct, el_v, el_dv, el_pd,
                  inertia, damping, fixed, crank, zsum, etaz,
                  el_code, el_a, el_b, el_par,
                  tq_code, tq_par, tq_tab_off, tq_tab_n, tab_t, tab_v,
                  tq_harm_off, tq_harm_n, harm_q, harm_a, body_tq_ptr, body_tq_idx,
                  cl_body_ptr, cl_body_idx, cl_el_ptr, cl_el_idx, local_idx):
    """Residual and Jacobian of cluster c at the trial speeds wnew (full-length array)."""
    b0 = cl_body_ptr[c]
    m = cl_body_ptr[c + 1] - b0
    for p in range(m):
        i = cl_body_idx[b0 + p]
        for q in range(m):
            jac[p, q] = 0.0
        th1 = theta[i] + 0.5 * h * (omega[i] + wnew[i])
        thb = 0.5 * (theta[i] + th1)
        irec_b, _ = crank_terms(crank, i, thb)
        irec1, direc1 = crank_terms(crank, i, th1)
        mt, dmt = body_torque(i, t1, th1, wnew[i], h, tq_code, tq_par, tq_tab_off, tq_tab_n,
                              tab_t, tab_v, tq_harm_off, tq_harm_n, harm_q, harm_a,
                              body_tq_ptr, body_tq_idx)
        w1 = wnew[i]
        r1 = mt - damping[i] * w1 - 0.5 * direc1 * w1 * w1 - zsum[i] * w1 + zw2[i]
        dr1 = dmt - damping[i] - direc1 * w1 - zsum[i]
        rnew[i] = r1
        mnew[i] = mt
        a = inertia[i] + irec_b + etaz[i]
        resid[p] = a * (w1 - omega[i]) - etaf[i] - 0.5 * h * (rlast[i] + r1)
        jac[p, p] = a - 0.5 * h * dr1
    for p in range(cl_el_ptr[c], cl_el_ptr[c + 1]):
        k = cl_el_idx[p]
        ia = el_a[k]
        ib = el_b[k]
        tha = theta[ia] + 0.5 * h * (omega[ia] + wnew[ia])
        thb_ = theta[ib] + 0.5 * h * (omega[ib] + wnew[ib])
        f, fe, fd, fv, ga, gb, ve, dve, ct = element_force(
            el_code[k], el_par[k], tha, thb_, wnew[ia], wnew[ib])
        el_f[k] = f
        el_fe[k] = fe
        el_ct[k] = ct
        el_v[k] = ve
        el_dv[k] = dve * wnew[ia]  # parametric power dV/dtheta_a * omega_a
        el_pd[k] = (f - fe) * (ga * wnew[ia] - gb * wnew[ib])  # dissipated power
        kk = fd * 0.5 * h + fv
        la = local_idx[ia]
        lb = local_idx[ib]
        if la >= 0:
            rnew[ia] -= ga * f
            resid[la] += 0.5 * h * ga * f
            jac[la, la] += 0.5 * h * ga * ga * kk
            if lb >= 0:
                jac[la, lb] -= 0.5 * h * ga * gb * kk
        if lb >= 0:
            rnew[ib] += gb * f
            resid[lb] -= 0.5 * h * gb * f
            jac[lb, lb] += 0.5 * h * gb * gb * kk
            if la >= 0:
                jac[lb, la] -= 0.5 * h * ga * gb * kk
    return m


@njit(cache=True)
def advance(target_step, dt, every, istate, theta, omega, acc, rlast, mlast, ubuf, vbuf,
            win_l, win_r, sh_uv_int, acc_e, el_f, el_ct, impacts, gap_steps,
            st_sum, st_sq, st_max, st_min, env_lo, env_hi,
            o_theta, o_omega, o_acc, o_sht, o_shw, o_elf, o_elct, o_envlo, o_envhi, o_energy,
            inertia, damping, fixed, crank, zsum, etaz,
            sh_left, sh_right, sh_z, sh_eta, sh_delay, sh_buf_off, sh_buf_len, sh_ap_m, sh_ap_g,
            el_code, el_a, el_b, el_par,
            tq_code, tq_par, tq_tab_off, tq_tab_n, tab_t, tab_v,
            tq_harm_off, tq_harm_n, harm_q, harm_a, body_tq_ptr, body_tq_idx,
            cl_body_ptr, cl_body_idx, cl_el_ptr, cl_el_idx, cl_linear, local_idx, max_cluster):
    """Advance the state from step istate[0] to `target_step`. Returns a status code.

    istate: [step, failed cluster, newton iterations total (low 62 bits)].
    """
    nb = theta.shape[0]
    ns = sh_z.shape[0]
    ne = el_code.shape[0]
    ncl = cl_body_ptr.shape[0] - 1
    h = dt
    zw2 = np.zeros(nb)
    etaf = np.zeros(nb)
    wnew = omega.copy()
    omega_old = omega.copy()
    rnew = np.zeros(nb)
    mnew = np.zeros(nb)
    vin_new = np.zeros(ns)
    uin_new = np.zeros(ns)
    resid = np.zeros(max_cluster)
    jac = np.zeros((max_cluster, max_cluster))
    el_fe = np.zeros(ne)
    el_v = np.zeros(ne)
    el_dv = np.zeros(ne)
    el_pd = np.zeros(ne)
    el_ct_prev = el_ct.copy()
    # dissipated and parametric power of every element at the start of this call
    el_dv_prev = np.zeros(ne)
    el_pd_prev = np.zeros(ne)
    for k in range(ne):
        ia = el_a[k]
        ib = el_b[k]
        f, fe, _, _, ga, gb, ve, dve, _ = element_force(el_code[k], el_par[k], theta[ia],
                                                        theta[ib], omega[ia], omega[ib])
        el_pd_prev[k] = (f - fe) * (ga * omega[ia] - gb * omega[ib])
        el_dv_prev[k] = dve * omega[ia]
        el_v[k] = ve
    nsig = ns + ne
    n = istate[0]
    newton_total = istate[2]
    while n < target_step:
        t1 = (n + 1) * h
        # 1. arriving waves at t1
        for i in range(nb):
            zw2[i] = 0.0
            etaf[i] = 0.0
        for j in range(ns):
            off = sh_buf_off[j]
            bl = sh_buf_len[j]
            m_ap = sh_ap_m[j]
            if m_ap >= 1:  # first-order Thiran all-pass: lossless fractional delay
                g = sh_ap_g[j]
                i1 = n + 1 - m_ap
                vin = g * vbuf[off + (i1 % bl)] + vbuf[off + ((i1 - 1) % bl)] - g * win_l[j]
                uin = g * ubuf[off + (i1 % bl)] + ubuf[off + ((i1 - 1) % bl)] - g * win_r[j]
            else:  # delay below 1.5 steps: linear interpolation
                pos = (n + 1) - sh_delay[j]
                vin = _read(vbuf, off, bl, pos)
                uin = _read(ubuf, off, bl, pos)
            vin_new[j] = vin
            uin_new[j] = uin
            L = sh_left[j]
            R = sh_right[j]
            z = sh_z[j]
            zw2[L] += 2.0 * z * vin
            zw2[R] += 2.0 * z * uin
            ez = sh_eta[j] * z
            etaf[L] += 2.0 * ez * (vin - win_l[j])
            etaf[R] += 2.0 * ez * (uin - win_r[j])
        # 2. clusters
        for i in range(nb):
            wnew[i] = omega[i] + h * acc[i] if fixed[i] == 0 else 0.0
        for c in range(ncl):
            m = cl_body_ptr[c + 1] - cl_body_ptr[c]
            if m == 0:
                continue
            b0 = cl_body_ptr[c]
            it = 0
            final = False
            while True:
                _eval_cluster(c, t1, h, wnew, theta, omega, rlast, zw2, etaf, resid, jac,
                              rnew, mnew, el_f, el_fe, el_ct, el_v, el_dv, el_pd,
                              inertia, damping, fixed, crank, zsum, etaz,
                              el_code, el_a, el_b, el_par,
                              tq_code, tq_par, tq_tab_off, tq_tab_n, tab_t, tab_v,
                              tq_harm_off, tq_harm_n, harm_q, harm_a, body_tq_ptr, body_tq_idx,
                              cl_body_ptr, cl_body_idx, cl_el_ptr, cl_el_idx, local_idx)
                it += 1
                if final:
                    break
                for p in range(m):
                    resid[p] = -resid[p]
                _solve_inplace(jac, resid, m)
                err = 0.0
                for p in range(m):
                    i = cl_body_idx[b0 + p]
                    wnew[i] += resid[p]
                    e = abs(resid[p]) / (1.0 + abs(wnew[i]))
                    if not (e <= err):  # also catches NaN
                        err = e
                if cl_linear[c] == 1:
                    final = True  # one step is exact; re-evaluate for R(t1)
                elif err < NEWTON_TOL:
                    break
                if it > NEWTON_MAXITER or not math.isfinite(err):
                    istate[0] = n
                    istate[1] = c
                    istate[2] = newton_total
                    return NEWTON_FAILED
            newton_total += it
        # 3. new state, departing waves
        for i in range(nb):
            omega_old[i] = omega[i]
            th1 = theta[i] + 0.5 * h * (omega[i] + wnew[i])
            # energy: external work, body damping (trapezoid)
            acc_e[E_WORK] += 0.5 * h * (mlast[i] * omega[i] + mnew[i] * wnew[i])
            acc_e[E_DAMP_BODY] += 0.5 * h * damping[i] * (omega[i] ** 2 + wnew[i] ** 2)
            if fixed[i] == 0:
                irec1, _ = crank_terms(crank, i, th1)
                acc[i] = (rnew[i] + etaf[i] / h) / (inertia[i] + irec1 + etaz[i])
            else:
                acc[i] = 0.0
                rnew[i] = 0.0
                mnew[i] = 0.0
            theta[i] = th1
            omega[i] = wnew[i]
            rlast[i] = rnew[i]
            mlast[i] = mnew[i]
        for j in range(ns):
            L = sh_left[j]
            R = sh_right[j]
            off = sh_buf_off[j]
            bl = sh_buf_len[j]
            slot = off + ((n + 1) % bl)
            uo = omega[L] - vin_new[j]
            vo = omega[R] - uin_new[j]
            prev_u = ubuf[off + (n % bl)]
            prev_v = vbuf[off + (n % bl)]
            ubuf[slot] = uo
            vbuf[slot] = vo
            sh_uv_int[j, 0] += 0.5 * h * (prev_u + uo)
            sh_uv_int[j, 1] += 0.5 * h * (prev_v + vo)
            # work of the end damping torques -eta Z d/dt(w - 2 w_in) on both end bodies
            ez = sh_eta[j] * sh_z[j]
            if ez != 0.0:
                acc_e[E_ETA] -= ez * ((omega[L] - omega_old[L]) - 2.0 * (vin_new[j] - win_l[j])) \
                    * 0.5 * (omega[L] + omega_old[L])
                acc_e[E_ETA] -= ez * ((omega[R] - omega_old[R]) - 2.0 * (uin_new[j] - win_r[j])) \
                    * 0.5 * (omega[R] + omega_old[R])
            win_l[j] = vin_new[j]
            win_r[j] = uin_new[j]
        for k in range(ne):
            # element dissipation (trapezoid) and parametric work -int dV/dtheta_a w_a dt
            acc_e[E_DAMP_ELEM] += 0.5 * h * (el_pd_prev[k] + el_pd[k])
            acc_e[E_PARAM] += 0.5 * h * (el_dv_prev[k] + el_dv[k])
            el_pd_prev[k] = el_pd[k]
            el_dv_prev[k] = el_dv[k]
            if el_code[k] == 3:
                if el_ct[k] != 0 and el_ct_prev[k] == 0:
                    impacts[k] += 1
                if el_ct[k] == 0:
                    gap_steps[k] += 1
            el_ct_prev[k] = el_ct[k]
        n += 1
        # 4. statistics and envelopes at full rate (shaft mid-span torque, element torque)
        for j in range(ns):
            pos = n - 0.5 * sh_delay[j]
            tm = sh_z[j] * (_read(ubuf, sh_buf_off[j], sh_buf_len[j], pos)
                            - _read(vbuf, sh_buf_off[j], sh_buf_len[j], pos))
            _stat(j, tm, st_sum, st_sq, st_max, st_min, env_lo, env_hi)
        for k in range(ne):
            tq = el_f[k] * el_par[k, 6] if el_code[k] == 3 else el_f[k]
            _stat(ns + k, tq, st_sum, st_sq, st_max, st_min, env_lo, env_hi)
        # 5. output sample
        if n % every == 0:
            o = n // every
            _write_output(o, n, h, theta, omega, acc, ubuf, vbuf, sh_uv_int, sh_z, sh_delay,
                          sh_buf_off, sh_buf_len, el_f, el_ct, el_code, el_par, el_v,
                          inertia, crank, acc_e, o_theta, o_omega, o_acc, o_sht, o_shw,
                          o_elf, o_elct, o_energy)
            for s in range(nsig):
                o_envlo[o, s] = env_lo[s]
                o_envhi[o, s] = env_hi[s]
                env_lo[s] = np.inf
                env_hi[s] = -np.inf
        ok = True
        for i in range(nb):
            if not math.isfinite(omega[i]):
                ok = False
        if not ok:
            istate[0] = n
            istate[2] = newton_total
            return NOT_FINITE
    istate[0] = n
    istate[2] = newton_total
    return OK


@njit(cache=True, inline="always")
def _stat(s, x, st_sum, st_sq, st_max, st_min, env_lo, env_hi):
    st_sum[s] += x
    st_sq[s] += x * x
    if x > st_max[s]:
        st_max[s] = x
    if x < st_min[s]:
        st_min[s] = x
    if x > env_hi[s]:
        env_hi[s] = x
    if x < env_lo[s]:
        env_lo[s] = x


@njit(cache=True)
def _write_output(o, n, h, theta, omega, acc, ubuf, vbuf, sh_uv_int, sh_z, sh_delay,
                  sh_buf_off, sh_buf_len, el_f, el_ct, el_code, el_par, el_v, inertia, crank,
                  acc_e, o_theta, o_omega, o_acc, o_sht, o_shw, o_elf, o_elct, o_energy):
    nb = theta.shape[0]
    ns = sh_z.shape[0]
    ne = el_f.shape[0]
    ke = 0.0
    for i in range(nb):
        o_theta[o, i] = theta[i]
        o_omega[o, i] = omega[i]
        o_acc[o, i] = acc[i]
        irec, _ = crank_terms(crank, i, theta[i])
        ke += 0.5 * (inertia[i] + irec) * omega[i] * omega[i]
    eshaft = 0.0
    for j in range(ns):
        off = sh_buf_off[j]
        bl = sh_buf_len[j]
        pos = n - 0.5 * sh_delay[j]
        o_sht[o, j] = sh_z[j] * (_read(ubuf, off, bl, pos) - _read(vbuf, off, bl, pos))
        o_shw[o, j, 0] = ubuf[off + (n % bl)]
        o_shw[o, j, 1] = vbuf[off + (n % bl)]
        o_shw[o, j, 2] = sh_uv_int[j, 0]
        o_shw[o, j, 3] = sh_uv_int[j, 1]
        # energy held by the shaft: Z * int_0^tau (u^2 + v^2) ds over the delay lines
        d = sh_delay[j]
        m = int(math.floor(d))
        sacc = 0.0
        for q in range(m):
            u0 = ubuf[off + ((n - q) % bl)]
            u1 = ubuf[off + ((n - q - 1) % bl)]
            v0 = vbuf[off + ((n - q) % bl)]
            v1 = vbuf[off + ((n - q - 1) % bl)]
            sacc += 0.5 * (u0 * u0 + u1 * u1 + v0 * v0 + v1 * v1)
        frac = d - m
        if frac > 0.0:
            u0 = ubuf[off + ((n - m) % bl)]
            v0 = vbuf[off + ((n - m) % bl)]
            ue = _read(ubuf, off, bl, n - d)
            ve = _read(vbuf, off, bl, n - d)
            sacc += 0.5 * frac * (u0 * u0 + ue * ue + v0 * v0 + ve * ve)
        eshaft += sh_z[j] * sacc * h
    velas = 0.0
    for k in range(ne):
        o_elf[o, k] = el_f[k] * el_par[k, 6] if el_code[k] == 3 else el_f[k]
        o_elct[o, k] = el_ct[k]
        velas += el_v[k]
    o_energy[o, 0] = acc_e[E_WORK]
    o_energy[o, 1] = ke
    o_energy[o, 2] = eshaft
    o_energy[o, 3] = velas
    o_energy[o, 4] = acc_e[E_DAMP_BODY]
    o_energy[o, 5] = acc_e[E_DAMP_ELEM]
    o_energy[o, 6] = acc_e[E_PARAM]
    o_energy[o, 7] = acc_e[E_ETA]


@njit(cache=True)
def initialize(theta, omega, acc, rlast, mlast, win_l, win_r, el_f, el_ct,
               inertia, damping, fixed, crank, zsum, etaz, sh_left, sh_right, sh_z,
               el_code, el_a, el_b, el_par,
               tq_code, tq_par, tq_tab_off, tq_tab_n, tab_t, tab_v,
               tq_harm_off, tq_harm_n, harm_q, harm_a, body_tq_ptr, body_tq_idx,
               cl_body_ptr, cl_body_idx, cl_el_ptr, cl_el_idx, local_idx, max_cluster):
    """R, external torque, acceleration and element forces at t = 0 (arriving waves set)."""
    nb = theta.shape[0]
    ns = sh_z.shape[0]
    ne = el_code.shape[0]
    zw2 = np.zeros(nb)
    etaf = np.zeros(nb)
    for j in range(ns):
        zw2[sh_left[j]] += 2.0 * sh_z[j] * win_l[j]
        zw2[sh_right[j]] += 2.0 * sh_z[j] * win_r[j]
    resid = np.zeros(max_cluster)
    jac = np.zeros((max_cluster, max_cluster))
    el_fe = np.zeros(ne)
    el_v = np.zeros(ne)
    el_dv = np.zeros(ne)
    el_pd = np.zeros(ne)
    for c in range(cl_body_ptr.shape[0] - 1):
        # h = 0: the trial state is the state at t = 0 itself
        _eval_cluster(c, 0.0, 0.0, omega, theta, omega, rlast, zw2, etaf, resid, jac,
                      rlast, mlast, el_f, el_fe, el_ct, el_v, el_dv, el_pd,
                      inertia, damping, fixed, crank, zsum, etaz,
                      el_code, el_a, el_b, el_par,
                      tq_code, tq_par, tq_tab_off, tq_tab_n, tab_t, tab_v,
                      tq_harm_off, tq_harm_n, harm_q, harm_a, body_tq_ptr, body_tq_idx,
                      cl_body_ptr, cl_body_idx, cl_el_ptr, cl_el_idx, local_idx)
    for k in range(ne):  # elements of clusters without free bodies
        if cl_body_ptr.shape[0] > 0:
            f, _, _, _, _, _, _, _, ct = element_force(el_code[k], el_par[k], theta[el_a[k]],
                                                       theta[el_b[k]], omega[el_a[k]],
                                                       omega[el_b[k]])
            el_f[k] = f
            el_ct[k] = ct
    for i in range(nb):
        if fixed[i] == 1:
            acc[i] = 0.0
            rlast[i] = 0.0
            mlast[i] = 0.0
        else:
            irec, _ = crank_terms(crank, i, theta[i])
            acc[i] = rlast[i] / (inertia[i] + irec + etaz[i])
