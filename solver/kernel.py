"""The wave-method time loop (numba, ``cache=True``). Plain SI arrays in, no Python inside.

One step t_n -> t_{n+1} (wave-method.md §2-§5):

1. every shaft end takes the wave arriving at t_{n+1} from the other end's delay line
   (delay tau = l/a, read between steps by centred 4-point Lagrange interpolation, which is
   passive, |H| <= 1, and adds a numerical damping of order (Omega dt)^4); it acts on its body as a radiation damper Z plus a
   known forcing 2 Z w_in, and the end damping eta adds the increment
   eta Z [(omega+ - omega) - 2 (w_in+ - w_in)];
2. every cluster (bodies tied by massless elements) is advanced by the trapezoidal rule,
   Newton on the cluster's new speeds with an analytic Jacobian; clusters are independent
   within a step because the waves decouple them;
3. every shaft end emits its departing wave u_out = omega - w_in into its delay line.

Residual of a free body i (h = dt):
    (I(theta_bar) + sum eta Z)(w+ - w) - 2 sum eta Z (w_in+ - w_in) - h/2 (R_n + R_{n+1}) = 0
    R = M(t, theta, w) - d w - 1/2 I'(theta) w^2 - sum Z (w - 2 w_in) + sum element torques

Speed notes. Arrays are packed (column constants below) so that every call has fewer than 30
arguments: CPython compiles longer calls as ``f(*args)``, which numba cannot inline. The time
loop is compiled without numba's reference counting (``_nrt=False``; it allocates nothing:
scratch arrays come from the caller) and with ``error_model="numpy"`` (no zero-division
checks); the two together made a step about 10 x cheaper.

Further (results equal to the earlier kernel up to floating-point reassociation,
tests/test_kernel_equivalence.py): a linear cluster (cl[c, C_LINEAR]) takes ONE residual
evaluation, its step by the inverse Jacobian precomputed for the run's dt (prepare_linear),
then R(t1) and the element forces at the result (_finish_linear); a lone linear body without
elements (C_SIMPLE) is solved in closed form. Delay-line slots come from a per-shaft ring
position (ihead), not from a modulo per read; the mid-span and short-delay read positions
are precomputed (k, mu) pairs. Time-only torque factors (tables, motor ripple) are evaluated
once per step (torque_time); engine harmonics with orders k * base use the angle-addition
recurrence (two transcendental calls instead of two per order); the crank inertia skips its
derivative where unused. Residual evaluations counted in istate[2]: 1 per linear cluster.
Cost: the inlining (write_output, _eval_cluster in both paths) made the cold-cache compile
about 3 x longer (~45-65 s instead of ~15-20 s on the 2-core machine; warm cache < 1 s).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# status codes returned by advance()
OK, NEWTON_FAILED, NOT_FINITE = 0, 1, 2
NEWTON_TOL = 1e-12
NEWTON_STALL = 1e-8  # accept a stalled Newton update below this (rounding floor)
NEWTON_MAXITER = 60

# bf: body floats
B_INERTIA, B_DAMPING, B_ZSUM, B_ETAZ, B_CRANK_MR2, B_CRANK_LAM, B_CRANK_PHASE, B_HAS_CRANK = range(8)
# bi: body ints
B_FIXED, B_LOCAL, B_TQ_START, B_TQ_END = range(4)
# bs: body state
S_THETA, S_OMEGA, S_ACC, S_RLAST, S_MLAST = range(5)
# scr: body scratch
W_NEW, W_ZW2, W_ETAF, W_RNEW, W_MNEW, W_OLD = range(6)
# sf: shaft floats; si: shaft ints; ss: shaft state
SH_Z, SH_ETA, SH_DELAY, SH_C0, SH_C1, SH_C2, SH_C3, SH_MID_MU, SH_LIN_MU = range(9)
SH_LEFT, SH_RIGHT, SH_OFF, SH_LEN, SH_BASE, SH_MID_K, SH_LIN_K = range(7)
SS_WIN_L, SS_WIN_R, SS_U_INT, SS_V_INT, SS_VIN_NEW, SS_UIN_NEW = range(6)
# ei: element ints; escr: element scratch
E_CODE, E_A, E_B = range(3)
X_F, X_FE, X_CT, X_V, X_DV, X_PD, X_DV_PREV, X_PD_PREV, X_CT_PREV = range(9)
# ti: torque ints
T_CODE, T_BODY, T_TAB_OFF, T_TAB_N, T_HARM_OFF, T_HARM_N, T_DENSE_OFF, T_DENSE_N = range(8)
# tf column of an engine torque holding the base order of its dense harmonics
TF_BASE_ORDER = 2
# tqs: per-step time-only torque factors (table value or profile; ripple)
Q_TAB, Q_RIPPLE = range(2)
# cl: cluster ints
C_B0, C_B1, C_E0, C_E1, C_LINEAR, C_INV_OFF, C_SIMPLE = range(7)
# stats columns
ST_SUM, ST_SQ, ST_MAX, ST_MIN, ST_LO, ST_HI = range(6)
# gear counters (gc): impacts, gap steps
G_IMPACTS, G_GAP = range(2)
# energy accumulator slots (acc_e) and output energy columns
E_WORK, E_DAMP_BODY, E_DAMP_ELEM, E_PARAM, E_ETA = 0, 1, 2, 3, 4
ENERGY_COLUMNS = ("work", "kinetic", "shaft", "elastic", "dissipated_bodies",
                  "dissipated_elements", "parametric", "end_damping")
EL_GEAR_CODE = 3


@njit(cache=True, inline="always", error_model="numpy")
def _back(h, a, bl):
    """Ring slot of step n - a when step n is in slot h (0 <= a < bl): no modulo."""
    p = h - a
    if p < 0:
        p += bl
    return p


@njit(cache=True, inline="always", error_model="numpy")
def _next(p, bl):
    """The ring slot after p."""
    p += 1
    if p == bl:
        p = 0
    return p


@njit(cache=True, inline="always", error_model="numpy")
def _read_back(buf, off, bl, h, k, mu):
    """Delay-line value k - mu steps before the step in slot h (linear interpolation):
    the value at fractional index i0 + mu, i0 = n - k."""
    p0 = _back(h, k, bl)
    x0 = buf[off + p0]
    if mu == 0.0:
        return x0
    return (1.0 - mu) * x0 + mu * buf[off + _next(p0, bl)]


@njit(cache=True, inline="always", error_model="numpy")
def _table(tab, off, n, t, default):
    """Piecewise-linear table tab[off:off+n] = (t, value), constant outside."""
    if n == 0:
        return default
    if t <= tab[off, 0]:
        return tab[off, 1]
    last = off + n - 1
    if t >= tab[last, 0]:
        return tab[last, 1]
    lo = off
    hi = last
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if tab[mid, 0] <= t:
            lo = mid
        else:
            hi = mid
    w = (t - tab[lo, 0]) / (tab[hi, 0] - tab[lo, 0])
    return tab[lo, 1] + w * (tab[hi, 1] - tab[lo, 1])


@njit(cache=True, inline="always", error_model="numpy")
def crank_inertia(bf, i, th):
    """I_rec [kg m^2] of body i's slider-crank at angle th (0 without a crank)."""
    if bf[i, B_HAS_CRANK] == 0.0:
        return 0.0
    lam = bf[i, B_CRANK_LAM]
    phi = th + bf[i, B_CRANK_PHASE]
    s = math.sin(phi)
    c = math.cos(phi)
    q = math.sqrt(1.0 - lam * lam * s * s)
    f = s + lam * s * c / q
    return bf[i, B_CRANK_MR2] * f * f


@njit(cache=True, inline="always", error_model="numpy")
def crank_terms(bf, i, th):
    """(I_rec, I_rec') [kg m^2, kg m^2/rad] of body i's slider-crank at angle th."""
    if bf[i, B_HAS_CRANK] == 0.0:
        return 0.0, 0.0
    mr2 = bf[i, B_CRANK_MR2]
    lam = bf[i, B_CRANK_LAM]
    phi = th + bf[i, B_CRANK_PHASE]
    s = math.sin(phi)
    c = math.cos(phi)
    q = math.sqrt(1.0 - lam * lam * s * s)
    f = s + lam * s * c / q
    # cos(2 phi) = c^2 - s^2 (one cosine fewer)
    df = c + lam * ((c * c - s * s) / q + lam * lam * s * s * c * c / (q * q * q))
    return mr2 * f * f, 2.0 * mr2 * f * df


@njit(cache=True, inline="always", error_model="numpy")
def torque_time(t, tf, ti, tab, tqs):
    """The time-only factors of every external torque at t, into tqs (once per step)."""
    for k in range(ti.shape[0]):
        code = ti[k, T_CODE]
        if code == 1:  # table
            tqs[k, Q_TAB] = _table(tab, ti[k, T_TAB_OFF], ti[k, T_TAB_N], t, 0.0)
        elif code >= 3:  # motor, engine: profile
            tqs[k, Q_TAB] = _table(tab, ti[k, T_TAB_OFF], ti[k, T_TAB_N], t, 1.0)
            if code == 3:
                tqs[k, Q_RIPPLE] = 1.0 + tf[k, 2] * math.sin(2.0 * math.pi * tf[k, 3] * t)


@njit(cache=True, inline="always", error_model="numpy")
def body_torque(i, th, w, h, bi, tf, ti, tqs, harm, btq):
    """External torque on body i [N m] and its derivative with respect to the new speed.

    tqs: the time-only factors at the step's time (torque_time)."""
    m = 0.0
    dm = 0.0
    for p in range(bi[i, B_TQ_START], bi[i, B_TQ_END]):
        k = btq[p]
        code = ti[k, T_CODE]
        if code == 0:  # constant
            m += tf[k, 0]
        elif code == 1:  # table
            m += tqs[k, Q_TAB]
        elif code == 2:  # drag
            c0 = tf[k, 0]
            c2 = tf[k, 1]
            vs = tf[k, 2]
            th_ = math.tanh(w / vs)
            m -= c0 * th_ + c2 * w * abs(w)
            dm -= c0 * (1.0 - th_ * th_) / vs + 2.0 * c2 * abs(w)
        elif code == 3:  # motor
            f = tqs[k, Q_TAB]
            tq = tf[k, 0]
            wb = tf[k, 1]
            rip = tqs[k, Q_RIPPLE]
            aw = abs(w)
            if aw <= wb:
                m += f * tq * rip
            else:
                m += f * tq * wb / aw * rip
                dm -= f * tq * wb / (aw * w) * rip
        else:  # engine: gas torque as a harmonic series in crank angle
            f = tqs[k, Q_TAB]
            mean = tf[k, 0]
            phase = tf[k, 1]
            s = 1.0
            ds = 0.0
            nd = ti[k, T_DENSE_N]
            if nd > 0:
                # orders k * base, k = 1..nd (amplitude 0 where absent): sin and cos of the
                # multiples by the angle-addition recurrence, two transcendental calls in all
                base = tf[k, TF_BASE_ORDER]
                x = base * (th - phase)
                s1 = math.sin(x)
                c1 = math.cos(x)
                sk = s1
                ck = c1
                d0 = ti[k, T_DENSE_OFF]
                for q in range(d0, d0 + nd):
                    s += harm[q, 1] * sk
                    ds += harm[q, 1] * harm[q, 0] * ck
                    sn = sk * c1 + ck * s1
                    ck = ck * c1 - sk * s1
                    sk = sn
            else:
                h0 = ti[k, T_HARM_OFF]
                for q in range(h0, h0 + ti[k, T_HARM_N]):
                    arg = harm[q, 0] * (th - phase)
                    s += harm[q, 1] * math.sin(arg)
                    ds += harm[q, 1] * harm[q, 0] * math.cos(arg)
            m += f * mean * s
            dm += f * mean * ds * 0.5 * h  # d theta+ / d omega+ = h/2
    return m, dm


@njit(cache=True, inline="always", error_model="numpy")
def element_force(code, ef, k, ta, tb, wa, wb):
    """Force law of massless element k.

    Returns (F, F_elastic, dF/ddelta, dF/ddelta_dot, g_a, g_b, V, dV/dtheta_a, contact):
    kinematics delta = g(theta_a) - g_b theta_b with g_a = dg/dtheta_a; the torque on a is
    -g_a F and on b +g_b F. V is the elastic energy, dV/dtheta_a its explicit change with
    theta_a (mesh stiffness variation), contact the flank in contact (gears).
    """
    if code == 0:  # linear spring-damper
        kk = ef[k, 0]
        c = ef[k, 1]
        d = ta - tb
        v = wa - wb
        return kk * d + c * v, kk * d, kk, c, 1.0, 1.0, 0.5 * kk * d * d, 0.0, 1
    if code == 1:  # progressive coupling
        kk = ef[k, 0]
        c = ef[k, 1]
        dr = ef[k, 2]
        d = ta - tb
        v = wa - wb
        x = d / dr
        fe = kk * d * (1.0 + x * x)
        ve = kk * (0.5 * d * d + 0.25 * d * d * x * x)
        return fe + c * v, fe, kk * (1.0 + 3.0 * x * x), c, 1.0, 1.0, ve, 0.0, 1
    if code == 2:  # elastic coupling with dry friction (tanh-regularised)
        kk = ef[k, 0]
        c = ef[k, 1]
        tfr = ef[k, 2]
        vs = ef[k, 3]
        d = ta - tb
        v = wa - wb
        th_ = math.tanh(v / vs)
        fe = kk * d
        return (fe + c * v + tfr * th_, fe, kk, c + tfr * (1.0 - th_ * th_) / vs, 1.0, 1.0,
                0.5 * kk * d * d, 0.0, 1)
    if code == 3:  # gear mesh with backlash
        k0 = ef[k, 0]
        eps = ef[k, 1]
        arg = ef[k, 2] * ta + ef[k, 3]
        half = 0.5 * ef[k, 4]
        c = ef[k, 5]
        ra = ef[k, 6]
        rb = ef[k, 7]
        kk = k0 * (1.0 + eps * math.cos(arg))
        dk = -k0 * eps * ef[k, 2] * math.sin(arg)
        d = ra * ta - rb * tb
        v = ra * wa - rb * wb
        if half == 0.0:  # both flanks in contact: linear
            ct = 1 if d > 0.0 else (-1 if d < 0.0 else 0)
            return kk * d + c * v, kk * d, kk, c, ra, rb, 0.5 * kk * d * d, 0.5 * dk * d * d, ct
        if d > half:
            p = d - half
            ct = 1
        elif d < -half:
            p = d + half
            ct = -1
        else:
            return 0.0, 0.0, 0.0, 0.0, ra, rb, 0.0, 0.0, 0
        fe = kk * p
        fd = c * v
        lim = abs(fe)
        ve = 0.5 * kk * p * p
        dve = 0.5 * dk * p * p
        if fd > lim:  # damping limited to |F_elastic|: never tensile, continuous at impact
            return fe + lim, fe, 2.0 * kk if fe > 0 else 0.0, 0.0, ra, rb, ve, dve, ct
        if fd < -lim:
            return fe - lim, fe, 0.0 if fe > 0 else 2.0 * kk, 0.0, ra, rb, ve, dve, ct
        return fe + fd, fe, kk, c, ra, rb, ve, dve, ct
    # Cardan joint followed by a torsional flexibility
    ca = math.cos(ef[k, 0])
    kk = ef[k, 1]
    c = ef[k, 2]
    s = math.sin(ta)
    co = math.cos(ta)
    psi = math.atan2(s * co * (1.0 - ca), ca * co * co + s * s)
    ga = ca / (1.0 - (1.0 - ca * ca) * co * co)
    d = ta + psi - tb
    v = ga * wa - wb
    return kk * d + c * v, kk * d, kk, c, ga, 1.0, 0.5 * kk * d * d, 0.0, 1


@njit(cache=True, inline="always", error_model="numpy")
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


@njit(cache=True, inline="always", error_model="numpy")
def _element_state(k, h, bs, scr, escr, ef, ei):
    """Evaluate element k at the trial speeds scr[:, W_NEW] (angles by the trapezoid over h)
    and store its force, elastic force, contact, energy and powers in escr.

    Returns (F, dF/ddelta, dF/ddelta_dot, g_a, g_b) for the cluster's residual and Jacobian."""
    ia = ei[k, E_A]
    ib = ei[k, E_B]
    wa = scr[ia, W_NEW]
    wb = scr[ib, W_NEW]
    tha = bs[ia, S_THETA] + 0.5 * h * (bs[ia, S_OMEGA] + wa)
    thb = bs[ib, S_THETA] + 0.5 * h * (bs[ib, S_OMEGA] + wb)
    f, fe, fd, fv, ga, gb, ve, dve, ct = element_force(ei[k, E_CODE], ef, k, tha, thb, wa, wb)
    escr[k, X_F] = f
    escr[k, X_FE] = fe
    escr[k, X_CT] = ct
    escr[k, X_V] = ve
    escr[k, X_DV] = dve * wa  # parametric power
    escr[k, X_PD] = (f - fe) * (ga * wa - gb * wb)  # dissipated power
    return f, fd, fv, ga, gb


@njit(cache=True, inline="always", error_model="numpy")
def _eval_cluster(c, h, bs, scr, resid, jac, escr, bf, bi, ef, ei, tf, ti, tqs, harm,
                  btq, cl, cb_idx, ce_idx):
    """Residual and Jacobian of cluster c at the trial speeds scr[:, W_NEW].

    Also leaves R(t1) and M(t1) of its bodies in scr and the element forces in escr.
    """
    b0 = cl[c, C_B0]
    m = cl[c, C_B1] - b0
    for p in range(m):
        i = cb_idx[b0 + p]
        for q in range(m):
            jac[p, q] = 0.0
        w0 = bs[i, S_OMEGA]
        w1 = scr[i, W_NEW]
        th0 = bs[i, S_THETA]
        th1 = th0 + 0.5 * h * (w0 + w1)
        irec_b = crank_inertia(bf, i, 0.5 * (th0 + th1))
        _, direc1 = crank_terms(bf, i, th1)
        mt, dmt = body_torque(i, th1, w1, h, bi, tf, ti, tqs, harm, btq)
        r1 = (mt - bf[i, B_DAMPING] * w1 - 0.5 * direc1 * w1 * w1 - bf[i, B_ZSUM] * w1
              + scr[i, W_ZW2])
        dr1 = dmt - bf[i, B_DAMPING] - direc1 * w1 - bf[i, B_ZSUM]
        scr[i, W_RNEW] = r1
        scr[i, W_MNEW] = mt
        a = bf[i, B_INERTIA] + irec_b + bf[i, B_ETAZ]
        resid[p] = a * (w1 - w0) - scr[i, W_ETAF] - 0.5 * h * (bs[i, S_RLAST] + r1)
        jac[p, p] = a - 0.5 * h * dr1
    for p in range(cl[c, C_E0], cl[c, C_E1]):
        k = ce_idx[p]
        f, fd, fv, ga, gb = _element_state(k, h, bs, scr, escr, ef, ei)
        kk = fd * 0.5 * h + fv
        ia = ei[k, E_A]
        ib = ei[k, E_B]
        la = bi[ia, B_LOCAL]
        lb = bi[ib, B_LOCAL]
        if la >= 0:
            scr[ia, W_RNEW] -= ga * f
            resid[la] += 0.5 * h * ga * f
            jac[la, la] += 0.5 * h * ga * ga * kk
            if lb >= 0:
                jac[la, lb] -= 0.5 * h * ga * gb * kk
        if lb >= 0:
            scr[ib, W_RNEW] += gb * f
            resid[lb] -= 0.5 * h * gb * f
            jac[lb, lb] += 0.5 * h * gb * gb * kk
            if la >= 0:
                jac[lb, la] -= 0.5 * h * ga * gb * kk
    return m


@njit(cache=True, inline="always", error_model="numpy")
def _finish_linear(c, h, bs, scr, escr, bf, bi, ef, ei, cl, cb_idx, ce_idx):
    """R(t1) of a linear cluster's bodies and its element forces at the solved speeds.

    Only the external torque M(t1) of the evaluation before is reused: in a linear cluster
    it does not depend on the speeds (constant or table torques)."""
    b0 = cl[c, C_B0]
    for p in range(cl[c, C_B1] - b0):
        i = cb_idx[b0 + p]
        w1 = scr[i, W_NEW]
        scr[i, W_RNEW] = (scr[i, W_MNEW] - bf[i, B_DAMPING] * w1 - bf[i, B_ZSUM] * w1
                          + scr[i, W_ZW2])
    for p in range(cl[c, C_E0], cl[c, C_E1]):
        k = ce_idx[p]
        f, _, _, ga, gb = _element_state(k, h, bs, scr, escr, ef, ei)
        ia = ei[k, E_A]
        ib = ei[k, E_B]
        if bi[ia, B_LOCAL] >= 0:
            scr[ia, W_RNEW] -= ga * f
        if bi[ib, B_LOCAL] >= 0:
            scr[ib, W_RNEW] += gb * f


# initialize() and prepare_linear() run once per run: they call a compiled (not inlined)
# copy, which keeps the cold-cache compile time down
_eval_cluster_once = njit(cache=True, error_model="numpy")(_eval_cluster.py_func)


@njit(cache=True, error_model="numpy")
def prepare_linear(h, bs, scr, escr, bf, bi, ef, ei, tf, ti, harm, btq, cl, cb_idx, ce_idx,
                   linv):
    """The inverse Jacobian of every linear cluster at step h into linv[cl[c, C_INV_OFF]:]
    (row-major m x m). It is constant: linear elements, no crank, speed-independent torques.

    scr, escr: scratch copies (overwritten)."""
    mc = 1
    for c in range(cl.shape[0]):
        mc = max(mc, cl[c, C_B1] - cl[c, C_B0])
    resid = np.zeros(mc)
    jac = np.zeros((mc, mc))
    col = np.zeros(mc)
    lu = np.zeros((mc, mc))
    tqs = np.zeros((ti.shape[0], 2))
    for c in range(cl.shape[0]):
        m = cl[c, C_B1] - cl[c, C_B0]
        if cl[c, C_LINEAR] == 0 or m == 0:
            continue
        _eval_cluster_once(c, h, bs, scr, resid, jac, escr, bf, bi, ef, ei, tf, ti, tqs, harm,
                      btq, cl, cb_idx, ce_idx)
        o = cl[c, C_INV_OFF]
        for q in range(m):
            for r in range(m):
                lu[r, :m] = jac[r, :m]
                col[r] = 1.0 if r == q else 0.0
            _solve_inplace(lu, col, m)
            for r in range(m):
                linv[o + r * m + q] = col[r]


@njit(cache=True, inline="always", error_model="numpy")
def _solve_linear(c, h, bs, scr, resid, jac, escr, bf, bi, ef, ei, tf, ti, tqs, harm, btq,
                  cl, cb_idx, ce_idx, linv):
    """One linear cluster: one residual evaluation, the step by the precomputed inverse
    Jacobian (exact: the residual is affine in the speeds), R(t1) and forces at the result."""
    b0 = cl[c, C_B0]
    m = cl[c, C_B1] - b0
    o = cl[c, C_INV_OFF]
    if cl[c, C_SIMPLE] == 1:
        # one free body, no element: (a + h/2 (d + Z)) w1 = a w0 + etaf + h/2 (R_n + M + 2 Z w_in)
        i = cb_idx[b0]
        mt, _ = body_torque(i, 0.0, 0.0, h, bi, tf, ti, tqs, harm, btq)
        w0 = bs[i, S_OMEGA]
        a = bf[i, B_INERTIA] + bf[i, B_ETAZ]
        w1 = (a * w0 + scr[i, W_ETAF] + 0.5 * h * (bs[i, S_RLAST] + mt + scr[i, W_ZW2])) * linv[o]
        scr[i, W_NEW] = w1
        scr[i, W_MNEW] = mt
        scr[i, W_RNEW] = mt - bf[i, B_DAMPING] * w1 - bf[i, B_ZSUM] * w1 + scr[i, W_ZW2]
        return
    _eval_cluster(c, h, bs, scr, resid, jac, escr, bf, bi, ef, ei, tf, ti, tqs, harm, btq,
                  cl, cb_idx, ce_idx)
    for p in range(m):
        d = 0.0
        for q in range(m):
            d -= linv[o + p * m + q] * resid[q]
        scr[cb_idx[b0 + p], W_NEW] += d
    _finish_linear(c, h, bs, scr, escr, bf, bi, ef, ei, cl, cb_idx, ce_idx)


@njit(cache=True, inline="always", error_model="numpy")
def _stat(st, s, x):
    st[s, ST_SUM] += x
    st[s, ST_SQ] += x * x
    if x > st[s, ST_MAX]:
        st[s, ST_MAX] = x
    if x < st[s, ST_MIN]:
        st[s, ST_MIN] = x
    if x > st[s, ST_HI]:
        st[s, ST_HI] = x
    if x < st[s, ST_LO]:
        st[s, ST_LO] = x


@njit(cache=True, error_model="numpy")
def initialize(bs, ss, escr, bf, bi, sf, si, ef, ei, tf, ti, tab, harm, btq, cl, cb_idx,
               ce_idx, max_cluster):
    """R, external torque, acceleration and element forces at t = 0 (arriving waves set)."""
    nb = bs.shape[0]
    scr = np.zeros((nb, 6))
    for i in range(nb):
        scr[i, W_NEW] = bs[i, S_OMEGA]
    for j in range(sf.shape[0]):
        scr[si[j, SH_LEFT], W_ZW2] += 2.0 * sf[j, SH_Z] * ss[j, SS_WIN_L]
        scr[si[j, SH_RIGHT], W_ZW2] += 2.0 * sf[j, SH_Z] * ss[j, SS_WIN_R]
    resid = np.zeros(max_cluster)
    jac = np.zeros((max_cluster, max_cluster))
    for k in range(ei.shape[0]):  # every element, also those between fixed bodies
        _element_state(k, 0.0, bs, scr, escr, ef, ei)  # h = 0: the state at t = 0 itself
    tqs = np.zeros((ti.shape[0], 2))
    torque_time(0.0, tf, ti, tab, tqs)
    for c in range(cl.shape[0]):
        # h = 0: the trial state is the state at t = 0 itself
        _eval_cluster_once(c, 0.0, bs, scr, resid, jac, escr, bf, bi, ef, ei, tf, ti, tqs,
                      harm, btq, cl, cb_idx, ce_idx)
    for i in range(nb):
        if bi[i, B_FIXED] == 1:
            bs[i, S_ACC] = 0.0
            bs[i, S_RLAST] = 0.0
            bs[i, S_MLAST] = 0.0
        else:
            irec, _ = crank_terms(bf, i, bs[i, S_THETA])
            bs[i, S_RLAST] = scr[i, W_RNEW]
            bs[i, S_MLAST] = scr[i, W_MNEW]
            bs[i, S_ACC] = scr[i, W_RNEW] / (bf[i, B_INERTIA] + irec + bf[i, B_ETAZ])
    for k in range(ei.shape[0]):
        escr[k, X_DV_PREV] = escr[k, X_DV]
        escr[k, X_PD_PREV] = escr[k, X_PD]
        escr[k, X_CT_PREV] = escr[k, X_CT]


@njit(cache=True, inline="always", error_model="numpy")
def write_output(o, n, h, bs, ubuf, vbuf, ihead, escr, st, acc_e, bf, sf, si, ei, ef,
                 o_body, o_sht, o_shw, o_elf, o_elct, o_env, o_energy, ss):
    """Store output sample o (state after step n; step n is in ring slot ihead[j])."""
    nb = bs.shape[0]
    ns = sf.shape[0]
    ne = ei.shape[0]
    ke = 0.0
    for i in range(nb):
        o_body[o, i, 0] = bs[i, S_THETA]
        o_body[o, i, 1] = bs[i, S_OMEGA]
        o_body[o, i, 2] = bs[i, S_ACC]
        irec = crank_inertia(bf, i, bs[i, S_THETA])
        ke += 0.5 * (bf[i, B_INERTIA] + irec) * bs[i, S_OMEGA] ** 2
    eshaft = 0.0
    for j in range(ns):
        off = si[j, SH_OFF]
        bl = si[j, SH_LEN]
        hd = ihead[j]
        d = sf[j, SH_DELAY]
        mk = si[j, SH_MID_K]
        mmu = sf[j, SH_MID_MU]
        o_sht[o, j] = sf[j, SH_Z] * (_read_back(ubuf, off, bl, hd, mk, mmu)
                                     - _read_back(vbuf, off, bl, hd, mk, mmu))
        o_shw[o, j, 0] = ubuf[off + hd]
        o_shw[o, j, 1] = vbuf[off + hd]
        o_shw[o, j, 2] = ss[j, SS_U_INT]
        o_shw[o, j, 3] = ss[j, SS_V_INT]
        # energy held by the shaft: Z * int_0^tau (u^2 + v^2) ds over the delay lines
        # (trapezoid over the samples n, n-1, .., n-mm, then the fractional end)
        mm = int(math.floor(d))
        p = hd
        u0 = ubuf[off + p]
        v0 = vbuf[off + p]
        a_prev = u0 * u0 + v0 * v0
        sacc = 0.0
        for q in range(mm):
            p = p - 1 if p > 0 else bl - 1
            u1 = ubuf[off + p]
            v1 = vbuf[off + p]
            a1 = u1 * u1 + v1 * v1
            sacc += 0.5 * (a_prev + a1)
            a_prev = a1
        frac = d - mm
        if frac > 0.0:
            # p is the slot of step n - mm; the end n - d lies frac before it
            pe = p - 1 if p > 0 else bl - 1
            ue = frac * ubuf[off + pe] + (1.0 - frac) * ubuf[off + p]
            ve = frac * vbuf[off + pe] + (1.0 - frac) * vbuf[off + p]
            sacc += 0.5 * frac * (a_prev + ue * ue + ve * ve)
        eshaft += sf[j, SH_Z] * sacc * h
    velas = 0.0
    for k in range(ne):
        f = escr[k, X_F]
        o_elf[o, k] = f * ef[k, 6] if ei[k, E_CODE] == EL_GEAR_CODE else f
        o_elct[o, k] = int(escr[k, X_CT])
        velas += escr[k, X_V]
    for s in range(ns + ne):
        o_env[o, s, 0] = st[s, ST_LO]
        o_env[o, s, 1] = st[s, ST_HI]
        st[s, ST_LO] = np.inf
        st[s, ST_HI] = -np.inf
    o_energy[o, 0] = acc_e[E_WORK]
    o_energy[o, 1] = ke
    o_energy[o, 2] = eshaft
    o_energy[o, 3] = velas
    o_energy[o, 4] = acc_e[E_DAMP_BODY]
    o_energy[o, 5] = acc_e[E_DAMP_ELEM]
    o_energy[o, 6] = acc_e[E_PARAM]
    o_energy[o, 7] = acc_e[E_ETA]


@njit(cache=True, error_model="numpy", _nrt=False, nogil=True)
def advance(target_step, dt, every, istate, bs, ubuf, vbuf, ss, escr, gc, st, acc_e, scr,
            resid, jac, ihead, tqs, linv,
            o_body, o_sht, o_shw, o_elf, o_elct, o_env, o_energy,
            bf, bi, sf, si, ef, ei, tf, ti, tab, harm, btq, cl, cb_idx, ce_idx, max_cluster):
    """Advance the state from step istate[0] to `target_step`. Returns a status code.

    istate: [step, failed cluster, residual evaluations so far]. Scratch (any contents):
    scr (nb, 6), resid (max_cluster,), jac (max_cluster, max_cluster), ihead (ns,) int,
    tqs (nt, 2). linv: the linear clusters' inverse Jacobians at this dt (prepare_linear).
    """
    nb = bs.shape[0]
    ns = sf.shape[0]
    ne = ei.shape[0]
    ncl = cl.shape[0]
    h = dt
    n = istate[0]
    evals = istate[2]
    for j in range(ns):  # ring slot of step n (the only modulo: once per call)
        ihead[j] = n % si[j, SH_LEN]
    while n < target_step:
        t1 = (n + 1) * h
        torque_time(t1, tf, ti, tab, tqs)
        # 1. waves arriving at t1 and the known forcing they bring
        for i in range(nb):
            scr[i, W_ZW2] = 0.0
            scr[i, W_ETAF] = 0.0
        for j in range(ns):
            off = si[j, SH_OFF]
            bl = si[j, SH_LEN]
            base = si[j, SH_BASE]
            hd = ihead[j]
            if base >= 0:  # centred 4-point Lagrange at i0 + mu, i0 = n - base (passive)
                c0 = sf[j, SH_C0]
                c1 = sf[j, SH_C1]
                c2 = sf[j, SH_C2]
                c3 = sf[j, SH_C3]
                q0 = _back(hd, base + 1, bl)
                q1 = _next(q0, bl)
                q2 = _next(q1, bl)
                q3 = _next(q2, bl)
                q0 += off
                q1 += off
                q2 += off
                q3 += off
                vin = c0 * vbuf[q0] + c1 * vbuf[q1] + c2 * vbuf[q2] + c3 * vbuf[q3]
                uin = c0 * ubuf[q0] + c1 * ubuf[q1] + c2 * ubuf[q2] + c3 * ubuf[q3]
            else:  # delay below 2 steps: linear interpolation at n + 1 - delay
                lk = si[j, SH_LIN_K]
                lmu = sf[j, SH_LIN_MU]
                vin = _read_back(vbuf, off, bl, hd, lk, lmu)
                uin = _read_back(ubuf, off, bl, hd, lk, lmu)
            ss[j, SS_VIN_NEW] = vin
            ss[j, SS_UIN_NEW] = uin
            L = si[j, SH_LEFT]
            R = si[j, SH_RIGHT]
            z = sf[j, SH_Z]
            scr[L, W_ZW2] += 2.0 * z * vin
            scr[R, W_ZW2] += 2.0 * z * uin
            ez = sf[j, SH_ETA] * z
            scr[L, W_ETAF] += 2.0 * ez * (vin - ss[j, SS_WIN_L])
            scr[R, W_ETAF] += 2.0 * ez * (uin - ss[j, SS_WIN_R])
        # 2. clusters: trapezoid; linear ones in one evaluation, the others by Newton from
        # an explicit predictor
        for i in range(nb):
            scr[i, W_NEW] = bs[i, S_OMEGA] + h * bs[i, S_ACC] if bi[i, B_FIXED] == 0 else 0.0
        for c in range(ncl):
            b0 = cl[c, C_B0]
            m = cl[c, C_B1] - b0
            if m == 0:
                continue
            if cl[c, C_LINEAR] == 1:
                _solve_linear(c, h, bs, scr, resid, jac, escr, bf, bi, ef, ei, tf, ti, tqs,
                              harm, btq, cl, cb_idx, ce_idx, linv)
                evals += 1
                continue
            it = 0
            err_prev = np.inf
            while True:
                _eval_cluster(c, h, bs, scr, resid, jac, escr, bf, bi, ef, ei, tf, ti, tqs,
                              harm, btq, cl, cb_idx, ce_idx)
                it += 1
                for p in range(m):
                    resid[p] = -resid[p]
                _solve_inplace(jac, resid, m)
                err = 0.0
                for p in range(m):
                    i = cb_idx[b0 + p]
                    scr[i, W_NEW] += resid[p]
                    e = abs(resid[p]) / (1.0 + abs(scr[i, W_NEW]))
                    if not (e <= err):  # also catches NaN
                        err = e
                if err < NEWTON_TOL:
                    break
                # converged to rounding: at large angles (|theta| ~ 1e3 rad) the mesh
                # deflection is a difference of large numbers and the update stalls near 1e-10
                if it >= 3 and err < NEWTON_STALL and err > 0.5 * err_prev:
                    break
                err_prev = err
                if it > NEWTON_MAXITER or not math.isfinite(err):
                    istate[0] = n
                    istate[1] = c
                    istate[2] = evals
                    return NEWTON_FAILED
            evals += it
        # 3. new state; energy bookkeeping (trapezoid)
        for i in range(nb):
            w0 = bs[i, S_OMEGA]
            w1 = scr[i, W_NEW]
            scr[i, W_OLD] = w0
            if bi[i, B_FIXED] == 1:
                scr[i, W_RNEW] = 0.0
                scr[i, W_MNEW] = 0.0
            acc_e[E_WORK] += 0.5 * h * (bs[i, S_MLAST] * w0 + scr[i, W_MNEW] * w1)
            acc_e[E_DAMP_BODY] += 0.5 * h * bf[i, B_DAMPING] * (w0 * w0 + w1 * w1)
            th1 = bs[i, S_THETA] + 0.5 * h * (w0 + w1)
            if bi[i, B_FIXED] == 0:
                irec1 = crank_inertia(bf, i, th1)
                bs[i, S_ACC] = ((scr[i, W_RNEW] + scr[i, W_ETAF] / h)
                                / (bf[i, B_INERTIA] + irec1 + bf[i, B_ETAZ]))
            else:
                bs[i, S_ACC] = 0.0
            bs[i, S_THETA] = th1
            bs[i, S_OMEGA] = w1
            bs[i, S_RLAST] = scr[i, W_RNEW]
            bs[i, S_MLAST] = scr[i, W_MNEW]
        # departing waves into the delay lines
        for j in range(ns):
            L = si[j, SH_LEFT]
            R = si[j, SH_RIGHT]
            off = si[j, SH_OFF]
            bl = si[j, SH_LEN]
            vin = ss[j, SS_VIN_NEW]
            uin = ss[j, SS_UIN_NEW]
            uo = bs[L, S_OMEGA] - vin
            vo = bs[R, S_OMEGA] - uin
            hd = ihead[j]
            prev = off + hd
            ss[j, SS_U_INT] += 0.5 * h * (ubuf[prev] + uo)
            ss[j, SS_V_INT] += 0.5 * h * (vbuf[prev] + vo)
            hd = _next(hd, bl)
            ihead[j] = hd
            ubuf[off + hd] = uo
            vbuf[off + hd] = vo
            ez = sf[j, SH_ETA] * sf[j, SH_Z]
            if ez != 0.0:  # work of the end damping torques -eta Z d/dt(omega - 2 w_in)
                wl0 = scr[L, W_OLD]
                wl1 = bs[L, S_OMEGA]
                wr0 = scr[R, W_OLD]
                wr1 = bs[R, S_OMEGA]
                acc_e[E_ETA] -= ez * ((wl1 - wl0) - 2.0 * (vin - ss[j, SS_WIN_L])) * 0.5 * (wl0 + wl1)
                acc_e[E_ETA] -= ez * ((wr1 - wr0) - 2.0 * (uin - ss[j, SS_WIN_R])) * 0.5 * (wr0 + wr1)
            ss[j, SS_WIN_L] = vin
            ss[j, SS_WIN_R] = uin
        for k in range(ne):
            acc_e[E_DAMP_ELEM] += 0.5 * h * (escr[k, X_PD_PREV] + escr[k, X_PD])
            acc_e[E_PARAM] += 0.5 * h * (escr[k, X_DV_PREV] + escr[k, X_DV])
            escr[k, X_PD_PREV] = escr[k, X_PD]
            escr[k, X_DV_PREV] = escr[k, X_DV]
            if ei[k, E_CODE] == EL_GEAR_CODE and ef[k, 4] > 0.0:  # meshes with backlash
                if escr[k, X_CT] != 0.0 and escr[k, X_CT_PREV] == 0.0:
                    gc[k, G_IMPACTS] += 1
                if escr[k, X_CT] == 0.0:
                    gc[k, G_GAP] += 1
            escr[k, X_CT_PREV] = escr[k, X_CT]
        n += 1
        # 4. statistics and envelopes at full rate (shaft mid-span, element torques)
        for j in range(ns):
            off = si[j, SH_OFF]
            bl = si[j, SH_LEN]
            hd = ihead[j]
            mk = si[j, SH_MID_K]
            mmu = sf[j, SH_MID_MU]
            _stat(st, j, sf[j, SH_Z] * (_read_back(ubuf, off, bl, hd, mk, mmu)
                                        - _read_back(vbuf, off, bl, hd, mk, mmu)))
        for k in range(ne):
            f = escr[k, X_F]
            _stat(st, ns + k, f * ef[k, 6] if ei[k, E_CODE] == EL_GEAR_CODE else f)
        # 5. output sample
        if n % every == 0:
            write_output(n // every, n, h, bs, ubuf, vbuf, ihead, escr, st, acc_e, bf, sf, si,
                         ei, ef, o_body, o_sht, o_shw, o_elf, o_elct, o_env, o_energy, ss)
            for i in range(nb):
                if not math.isfinite(bs[i, S_OMEGA]):
                    istate[0] = n
                    istate[2] = evals
                    return NOT_FINITE
    istate[0] = n
    istate[2] = evals
    return OK
