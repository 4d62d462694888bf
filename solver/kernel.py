"""The wave-method time loop (numba, ``cache=True``). Plain SI arrays in, no Python inside.

One step t_n -> t_{n+1} (wave-method.md §2-§5), for every cluster (bodies tied by massless
elements; a body without elements is a cluster of its own):

1. every shaft end at the cluster takes the wave arriving at t_{n+1} from its delay line
   (delay tau = l/a, read between steps by centred 4-point Lagrange interpolation, which is
   passive, |H| <= 1, and adds a numerical damping of order (Omega dt)^4; delays below two
   steps by linear interpolation); it acts on its body as a radiation damper Z plus a known
   forcing 2 Z w_in, and the end damping eta adds the increment
   eta Z [(omega+ - omega) - 2 (w_in+ - w_in)];
2. the cluster is advanced by the trapezoidal rule: a linear cluster in closed form by its
   inverse Jacobian (precomputed for the run's dt, prepare_linear), the others by Newton on
   the new speeds with an analytic Jacobian;
3. every shaft end at the cluster emits its departing wave u_out = omega - w_in.

Residual of a free body i (h = dt):
    (I(theta_bar) + sum eta Z)(w+ - w) - 2 sum eta Z (w_in+ - w_in) - h/2 (R_n + R_{n+1}) = 0
    R = M(t, theta, w) - d w - 1/2 I'(theta) w^2 - sum Z (w - 2 w_in) + sum element torques

Time blocks and the schedule. A wave needs at least one transit time to cross a shaft, so
a cluster can be advanced some steps on its own: the waves it reads in them left the far ends
earlier. Each shaft end has a look-ahead D (assembly.look_ahead: the steps it may run ahead of
the far end's departures, about the transit time less two steps of interpolation). advance()
runs rounds: a front moves on by `block` steps, and the clusters one after another each read
their ends' arriving waves, advance up to front - lag_c and write their ends' departing waves
straight away; then every shaft does its own bookkeeping (mid-span torque, statistics, stored
energy) up to where both its ends have got. A cluster processed later in a round reads the
waves its neighbours wrote in that round. With the clusters in two colours (no shaft joins
two of one colour: chains, trees), the first colour running first and Dmin steps behind the
second (assembly.skew), blocks of 2 Dmin instead of Dmin are safe: half as many rounds, whose
fixed costs count because blocks are short, and all clusters stay within Dmin steps.

The common cluster kinds run with their whole state in registers: one free body without
elements (KIND_SIMPLE: linear with constant torques; KIND_NSINGLE: Newton, e.g. a motor
rotor or a crank throw), and two free bodies joined by one element (KIND_PAIR: linear, the
links of a chain of shafts, springs and linear couplings; KIND_NPAIR: Newton, a gear mesh or
a non-linear coupling), with the arithmetic of the generic path. Results do not depend on
the block length (each cluster does the same arithmetic in the same order; energy sums are
kept per cluster, and the rounds sit on a grid of absolute steps, so every output sample
receives its contributions in the same order), so a run advanced in chunks is bit-for-bit
the same run.

Delay lines are rings of `bl` slots (one per shaft and direction), stored twice in a row
(slot p at p and p + bl) so that the 4 consecutive samples of an interpolation never wrap.

Speed notes. Helpers take tuples of arrays (state, outputs, model) so that every call has
fewer than 30 arguments (CPython compiles longer calls as ``f(*args)``, which numba cannot
inline). The time loop is compiled without numba's reference counting (``_nrt=False``; it
allocates nothing) and with ``error_model="numpy"`` (no zero-division checks). The per-round
passes are inlined into advance(): called, their many array arguments cost more than a short
block's loops (same-process A/B, chain10: -8 %).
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
NEWTON_ACCEPT = 1e-6
"""An update below this (relative) is accepted without evaluating the residual again: with
Newton's quadratic convergence the next update would be ~1e-12 (1e-13..1e-16 measured on
both presets); the forces and torques are carried to the accepted speeds to first order."""

# bf: body floats
(B_INERTIA, B_DAMPING, B_ZSUM, B_ETAZ, B_CRANK_MR2, B_CRANK_LAM, B_CRANK_PHASE, B_HAS_CRANK,
 B_INV_A, B_MCONST) = range(10)
# bi: body ints
B_FIXED, B_LOCAL, B_TQ_START, B_TQ_END = range(4)
# bs: body state
S_THETA, S_OMEGA, S_ACC, S_RLAST, S_MLAST = range(5)
# scr: body scratch
W_NEW, W_ZW2, W_ETAF, W_RNEW, W_MNEW, W_OLD = range(6)
# sf: shaft floats; si: shaft ints (u ring at SH_UOFF, v ring at SH_VOFF, each 2 * SH_LEN)
SH_Z, SH_DELAY, SH_MID_C0, SH_MID_C1 = range(4)
SH_UOFF, SH_VOFF, SH_LEN, SH_MID_K, SH_CL_L, SH_CL_R = range(6)
# eni / enf: shaft ends (sorted by cluster); es: end state
EN_BODY, EN_SHAFT, EN_SIDE, EN_RD, EN_WR, EN_LEN, EN_BACK, EN_LOCAL = range(8)
EN_Z, EN_EZ, EN_C0, EN_C1, EN_C2, EN_C3 = range(6)
ES_WIN, ES_WNEW, ES_INT = range(3)
# ei: element ints; escr: element scratch; lel: linear element constants
E_CODE, E_A, E_B = range(3)
X_F, X_FE, X_CT, X_V, X_DV, X_PD, X_DV_PREV, X_PD_PREV, X_CT_PREV, X_S = range(10)
L_K, L_C, L_GA, L_GB, L_SCALE, L_GEAR = range(6)
# ti: torque ints
T_CODE, T_BODY, T_TAB_OFF, T_TAB_N, T_HARM_OFF, T_HARM_N, T_DENSE_OFF, T_DENSE_N = range(8)
# tf column of an engine torque holding the base order of its dense harmonics
TF_BASE_ORDER = 2
# tqs: per-step time-only torque factors (table value or profile; ripple)
Q_TAB, Q_RIPPLE = range(2)
# cl: cluster ints (bodies, elements, shaft ends: ranges into cb_idx, ce_idx, the ends)
C_B0, C_B1, C_E0, C_E1, C_LINEAR, C_INV_OFF, C_N0, C_N1, C_KIND, C_LAG, C_ORDER = range(11)
# (C_ORDER: row r holds the r-th cluster a round runs, not a property of cluster r)
# cluster kinds: generic (linear step or Newton); linear: one body, two bodies and one
# element; non-linear (Newton): one body, two bodies and one element
KIND_GENERIC, KIND_SIMPLE, KIND_PAIR, KIND_NSINGLE, KIND_NPAIR = range(5)
# stats columns
ST_SUM, ST_SQ, ST_MAX, ST_MIN, ST_LO, ST_HI = range(6)
# gear counters (gc): impacts, gap steps
G_IMPACTS, G_GAP = range(2)
# istate: steps done, failed cluster, residual evaluations, step of a failure
I_STEP, I_CLUSTER, I_EVALS, I_FAIL_STEP = range(4)
# per-cluster energy accumulators (acc) and output energy columns
A_WORK, A_DAMP_BODY, A_DAMP_ELEM, A_PARAM, A_ETA = range(5)
ENERGY_COLUMNS = ("work", "kinetic", "shaft", "elastic", "dissipated_bodies",
                  "dissipated_elements", "parametric", "end_damping")
EL_GEAR_CODE = 3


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
            ivs = 1.0 / tf[k, 2]  # 1 / regularisation speed (off the w -> torque path)
            th_ = math.tanh(w * ivs)
            m -= c0 * th_ + c2 * w * abs(w)
            dm -= c0 * (1.0 - th_ * th_) * ivs + 2.0 * c2 * abs(w)
        elif code == 3:  # motor
            f = tqs[k, Q_TAB]
            tq = tf[k, 0]
            wb = tf[k, 1]
            rip = tqs[k, Q_RIPPLE]
            aw = abs(w)
            if aw <= wb:
                m += f * tq * rip
            else:
                iaw = 1.0 / aw
                m += f * tq * wb * iaw * rip
                dm -= f * tq * wb * iaw / w * rip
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
def gear_force(ef, k, ta, tb, wa, wb, x0, s0, c0):
    """element_force of gear mesh k, given sin and cos of the mesh angle at x0 (near
    teeth_from * theta_a + phase: Newton iterations reuse those of their first one)."""
    k0 = ef[k, 0]
    eps = ef[k, 1]
    arg = ef[k, 2] * ta + ef[k, 3]
    half = 0.5 * ef[k, 4]
    c = ef[k, 5]
    ra = ef[k, 6]
    rb = ef[k, 7]
    if eps != 0.0:
        # sin, cos of arg from those at x0 (arg - x0: a Newton correction, << 1e-3 rad)
        dx = arg - x0
        if dx == 0.0:
            sn = s0
            cs = c0
        elif abs(dx) < 1e-3:
            cd = 1.0 - 0.5 * dx * dx * (1.0 - dx * dx / 12.0)
            sd = dx * (1.0 - dx * dx / 6.0)
            sn = s0 * cd + c0 * sd
            cs = c0 * cd - s0 * sd
        else:
            sn = math.sin(arg)
            cs = math.cos(arg)
        kk = k0 * (1.0 + eps * cs)
        dk = -k0 * eps * ef[k, 2] * sn
    else:
        kk = k0
        dk = 0.0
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
        arg = ef[k, 2] * ta + ef[k, 3]
        if ef[k, 1] != 0.0:
            return gear_force(ef, k, ta, tb, wa, wb, arg, math.sin(arg), math.cos(arg))
        return gear_force(ef, k, ta, tb, wa, wb, arg, 0.0, 1.0)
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
def _torque_time(c, t, bi, tf, ti, tab, tqs, btq, cl, cb_idx):
    """The time-only factors (table value, profile, ripple) at t of the external torques on
    cluster c's bodies, into tqs."""
    for p in range(cl[c, C_B0], cl[c, C_B1]):
        i = cb_idx[p]
        for q in range(bi[i, B_TQ_START], bi[i, B_TQ_END]):
            k = btq[q]
            code = ti[k, T_CODE]
            if code == 1:  # table
                tqs[k, Q_TAB] = _table(tab, ti[k, T_TAB_OFF], ti[k, T_TAB_N], t, 0.0)
            elif code >= 3:  # motor, engine: profile
                tqs[k, Q_TAB] = _table(tab, ti[k, T_TAB_OFF], ti[k, T_TAB_N], t, 1.0)
                if code == 3:
                    tqs[k, Q_RIPPLE] = 1.0 + tf[k, 2] * math.sin(2.0 * math.pi * tf[k, 3] * t)


@njit(cache=True, inline="always", error_model="numpy")
def _tap4(src, k, c0, c1, c2, c3):
    """The arriving wave of step k: weights c0..c3 on the 4 samples src[k .. k + 3]."""
    return c0 * src[k] + c1 * src[k + 1] + c2 * src[k + 2] + c3 * src[k + 3]


@njit(cache=True, inline="always", error_model="numpy")
def _emit_envelope(o_env, st, o, s, lo, hi):
    """Output sample o of signal s's envelope (lo, hi since the last sample), folded into
    its run max/min; returns the reset envelope (inf, -inf)."""
    o_env[o, s, 0] = lo
    o_env[o, s, 1] = hi
    if hi > st[s, ST_MAX]:
        st[s, ST_MAX] = hi
    if lo < st[s, ST_MIN]:
        st[s, ST_MIN] = lo
    return np.inf, -np.inf


@njit(cache=True, inline="always", error_model="numpy")
def _block_arrivals(p0, p1, nk, wav, es, eslot, eni, enf, winb, zwb, etb, nb, any_eta):
    """The waves arriving at shaft ends p0 .. p1 - 1 (one cluster's) in each step of the
    cluster's block (winb[p, k]: end p, its step n + k -> n + k + 1) and the forcing they
    bring to the free bodies (zwb = sum 2 Z w_in, etb = sum 2 eta Z (w_in+ - w_in), per
    body and step).

    All of them left the far ends before (advance: the schedule); in the doubled rings the
    samples of a whole block are consecutive (no wrap). A body's ends are consecutive
    (assembly sorts them): the first one sets the body's rows, the others add to them, so
    rows of bodies without shaft ends stay zero (and etb stays zero when no shaft has end
    damping)."""
    for p in range(p0, p1):
        i0 = eslot[p] - eni[p, EN_BACK]
        if i0 < 0:
            i0 += eni[p, EN_LEN]
        i0 += eni[p, EN_RD]
        c0 = enf[p, EN_C0]
        c1 = enf[p, EN_C1]
        c2 = enf[p, EN_C2]
        c3 = enf[p, EN_C3]
        # 1-D views indexed by range variables: no negative-index fix-ups in the loops
        src = wav[i0:i0 + nk + 3]
        wi = winb[p]
        i = eni[p, EN_LOCAL]
        if i < nb:  # a free body: the wave and its forcing in one pass
            z2 = 2.0 * enf[p, EN_Z]
            first = p == 0 or eni[p - 1, EN_LOCAL] != i
            zi = zwb[i]
            if first:
                for k in range(nk):
                    x = _tap4(src, k, c0, c1, c2, c3)
                    wi[k] = x
                    zi[k] = z2 * x
            else:
                for k in range(nk):
                    x = _tap4(src, k, c0, c1, c2, c3)
                    wi[k] = x
                    zi[k] += z2 * x
            if any_eta:
                ez2 = 2.0 * enf[p, EN_EZ]
                ti_ = etb[i]
                d0 = ez2 * (wi[0] - es[p, ES_WIN])
                if first:
                    ti_[0] = d0
                    for k in range(1, nk):
                        ti_[k] = ez2 * (wi[k] - wi[k - 1])
                else:
                    ti_[0] += d0
                    for k in range(1, nk):
                        ti_[k] += ez2 * (wi[k] - wi[k - 1])
        else:  # an end at a fixed body: only its wave (for the departures)
            for k in range(nk):
                wi[k] = _tap4(src, k, c0, c1, c2, c3)


@njit(cache=True, inline="always", error_model="numpy")
def _update_bodies(c, h, bs, scr, acc, bf, cl, cb_idx):
    """New state of cluster c's bodies from the solved speeds (trapezoid); body energies,
    including the work of the end damping torques -eta Z d/dt(omega - 2 w_in)."""
    work = 0.0
    damp = 0.0
    eta = 0.0
    for p in range(cl[c, C_B0], cl[c, C_B1]):
        i = cb_idx[p]
        w0 = bs[i, S_OMEGA]
        w1 = scr[i, W_NEW]
        scr[i, W_OLD] = w0
        work += 0.5 * h * (bs[i, S_MLAST] * w0 + scr[i, W_MNEW] * w1)
        damp += 0.5 * h * bf[i, B_DAMPING] * (w0 * w0 + w1 * w1)
        eta -= 0.5 * (w0 + w1) * (bf[i, B_ETAZ] * (w1 - w0) - scr[i, W_ETAF])
        th1 = bs[i, S_THETA] + 0.5 * h * (w0 + w1)
        if bf[i, B_HAS_CRANK] == 0.0:
            bs[i, S_ACC] = (scr[i, W_RNEW] + scr[i, W_ETAF] / h) * bf[i, B_INV_A]
        else:
            irec1 = crank_inertia(bf, i, th1)
            bs[i, S_ACC] = ((scr[i, W_RNEW] + scr[i, W_ETAF] / h)
                            / (bf[i, B_INERTIA] + irec1 + bf[i, B_ETAZ]))
        bs[i, S_THETA] = th1
        bs[i, S_OMEGA] = w1
        bs[i, S_RLAST] = scr[i, W_RNEW]
        bs[i, S_MLAST] = scr[i, W_MNEW]
    acc[c, A_WORK] += work
    acc[c, A_DAMP_BODY] += damp
    acc[c, A_ETA] += eta


@njit(cache=True, inline="always", error_model="numpy")
def _stat(st, s, x):
    """Full-rate statistics of signal s (max/min are folded in from the envelope)."""
    st[s, ST_SUM] += x
    st[s, ST_SQ] += x * x
    if x > st[s, ST_HI]:
        st[s, ST_HI] = x
    if x < st[s, ST_LO]:
        st[s, ST_LO] = x


@njit(cache=True, inline="always", error_model="numpy")
def _fold(st, s, reset):
    """Fold the envelope of signal s into its max/min (and start a new interval)."""
    if st[s, ST_HI] > st[s, ST_MAX]:
        st[s, ST_MAX] = st[s, ST_HI]
    if st[s, ST_LO] < st[s, ST_MIN]:
        st[s, ST_MIN] = st[s, ST_LO]
    if reset:
        st[s, ST_LO] = np.inf
        st[s, ST_HI] = -np.inf


@njit(cache=True, inline="always", error_model="numpy")
def _after_elements(c, h, escr, gc, st, acc, ef, ei, lel, cl, ce_idx, ns):
    """Element energies (trapezoid), gear contact counters and statistics of cluster c."""
    de = 0.0
    par = 0.0
    for p in range(cl[c, C_E0], cl[c, C_E1]):
        k = ce_idx[p]
        de += 0.5 * h * (escr[k, X_PD_PREV] + escr[k, X_PD])
        par += 0.5 * h * (escr[k, X_DV_PREV] + escr[k, X_DV])
        escr[k, X_PD_PREV] = escr[k, X_PD]
        escr[k, X_DV_PREV] = escr[k, X_DV]
        if lel[k, L_GEAR] == 2.0:  # a mesh with backlash
            if escr[k, X_CT] != 0.0 and escr[k, X_CT_PREV] == 0.0:
                gc[k, G_IMPACTS] += 1
            if escr[k, X_CT] == 0.0:
                gc[k, G_GAP] += 1
        escr[k, X_CT_PREV] = escr[k, X_CT]
        _stat(st, ns + k, escr[k, X_F] * lel[k, L_SCALE])
    acc[c, A_DAMP_ELEM] += de
    acc[c, A_PARAM] += par


@njit(cache=True, inline="always", error_model="numpy")
def _cluster_output(c, o, bs, escr, st, acc, out, bf, lel, cl, cb_idx, ce_idx, ns):
    """Output sample o of cluster c: its bodies, elements and energy shares."""
    o_body, o_sht, o_shw, o_elf, o_elct, o_env, o_energy = out
    ke = 0.0
    for p in range(cl[c, C_B0], cl[c, C_B1]):
        i = cb_idx[p]
        o_body[o, i, 0] = bs[i, S_THETA]
        o_body[o, i, 1] = bs[i, S_OMEGA]
        o_body[o, i, 2] = bs[i, S_ACC]
        irec = crank_inertia(bf, i, bs[i, S_THETA])
        ke += 0.5 * (bf[i, B_INERTIA] + irec) * bs[i, S_OMEGA] ** 2
    velas = 0.0
    for p in range(cl[c, C_E0], cl[c, C_E1]):
        k = ce_idx[p]
        o_elf[o, k] = escr[k, X_F] * lel[k, L_SCALE]
        o_elct[o, k] = int(escr[k, X_CT])
        velas += escr[k, X_V]
        s = ns + k
        o_env[o, s, 0] = st[s, ST_LO]
        o_env[o, s, 1] = st[s, ST_HI]
        _fold(st, s, True)
    o_energy[o, 0] += acc[c, A_WORK]
    o_energy[o, 1] += ke
    o_energy[o, 3] += velas
    o_energy[o, 4] += acc[c, A_DAMP_BODY]
    o_energy[o, 5] += acc[c, A_DAMP_ELEM]
    o_energy[o, 6] += acc[c, A_PARAM]
    o_energy[o, 7] += acc[c, A_ETA]


@njit(cache=True, inline="always", error_model="numpy")
def _linear_step(c, h, bs, scr, resid, escr, bf, bi, tf, ti, tqs, harm, btq, ei, lel, cl,
                 cb_idx, ce_idx, linv):
    """One step of a linear cluster in closed form: J w+ = rhs with the precomputed J^-1.

    With F = F0 + (k h/2 + c) (g_a w_a+ - g_b w_b+), F0 = k (g_a th_a* - g_b th_b*) at
    th* = th + h/2 w (the new angles for w+ = 0), the residual is affine in w+."""
    b0 = cl[c, C_B0]
    m = cl[c, C_B1] - b0
    o = cl[c, C_INV_OFF]
    hh = 0.5 * h
    for p in range(m):
        i = cb_idx[b0 + p]
        mt, _ = body_torque(i, 0.0, 0.0, h, bi, tf, ti, tqs, harm, btq)
        scr[i, W_MNEW] = mt
        resid[p] = ((bf[i, B_INERTIA] + bf[i, B_ETAZ]) * bs[i, S_OMEGA] + scr[i, W_ETAF]
                    + hh * (bs[i, S_RLAST] + mt + scr[i, W_ZW2]))
    for p in range(cl[c, C_E0], cl[c, C_E1]):
        k = ce_idx[p]
        ia = ei[k, E_A]
        ib = ei[k, E_B]
        ga = lel[k, L_GA]
        gb = lel[k, L_GB]
        f0 = lel[k, L_K] * (ga * (bs[ia, S_THETA] + hh * bs[ia, S_OMEGA])
                            - gb * (bs[ib, S_THETA] + hh * bs[ib, S_OMEGA]))
        escr[k, X_F] = f0
        la = bi[ia, B_LOCAL]
        lb = bi[ib, B_LOCAL]
        if la >= 0:
            resid[la] -= hh * ga * f0
        if lb >= 0:
            resid[lb] += hh * gb * f0
    for p in range(m):
        w = 0.0
        for q in range(m):
            w += linv[o + p * m + q] * resid[q]
        i = cb_idx[b0 + p]
        scr[i, W_NEW] = w
        scr[i, W_RNEW] = (scr[i, W_MNEW] - (bf[i, B_DAMPING] + bf[i, B_ZSUM]) * w
                          + scr[i, W_ZW2])
    for p in range(cl[c, C_E0], cl[c, C_E1]):
        k = ce_idx[p]
        ia = ei[k, E_A]
        ib = ei[k, E_B]
        ga = lel[k, L_GA]
        gb = lel[k, L_GB]
        kk = lel[k, L_K]
        wa = scr[ia, W_NEW]
        wb = scr[ib, W_NEW]
        v = ga * wa - gb * wb
        fe = escr[k, X_F] + hh * kk * v
        f = fe + lel[k, L_C] * v
        d = fe / kk if kk != 0.0 else 0.0
        escr[k, X_F] = f
        escr[k, X_FE] = fe
        escr[k, X_V] = 0.5 * fe * d
        escr[k, X_DV] = 0.0
        escr[k, X_PD] = (f - fe) * v
        if lel[k, L_GEAR] != 0.0:
            escr[k, X_CT] = 1.0 if d > 0.0 else (-1.0 if d < 0.0 else 0.0)
        else:
            escr[k, X_CT] = 1.0
        if bi[ia, B_LOCAL] >= 0:
            scr[ia, W_RNEW] -= ga * f
        if bi[ib, B_LOCAL] >= 0:
            scr[ib, W_RNEW] += gb * f


@njit(cache=True, inline="always", error_model="numpy")
def _newton_step(c, h, bs, scr, resid, jac, escr, bf, bi, ef, ei, tf, ti, tqs, harm, btq,
                 cl, cb_idx, ce_idx):
    """One step of a non-linear cluster by Newton from an explicit predictor.

    Returns the residual evaluations, or -1 if Newton failed."""
    b0 = cl[c, C_B0]
    m = cl[c, C_B1] - b0
    for p in range(m):
        i = cb_idx[b0 + p]
        scr[i, W_NEW] = bs[i, S_OMEGA] + h * bs[i, S_ACC]
    it = 0
    err_prev = np.inf
    while True:
        _eval_cluster(c, h, bs, scr, resid, jac, escr, bf, bi, ef, ei, tf, ti, tqs, harm,
                      btq, cl, cb_idx, ce_idx)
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
            return it
        # converged to rounding: at large angles (|theta| ~ 1e3 rad) the mesh deflection
        # is a difference of large numbers and the update stalls near 1e-10
        if it >= 3 and err < NEWTON_STALL and err > 0.5 * err_prev:
            return it
        err_prev = err
        if it > NEWTON_MAXITER or not math.isfinite(err):
            return -1


@njit(cache=True, inline="always", error_model="numpy")
def _body_rows(i, zwb, etb, wb):
    """Body i's rows of the block scratch (forcing zwb, etb; new speeds wb) as 1-D views:
    indexed by the step loop's range variable they need no negative-index fix-ups."""
    return zwb[i], etb[i], wb[i]


@njit(cache=True, inline="always", error_model="numpy")
def _simple_block(c, n, nk, rem0, o0, every, h, bs, scr, acc, zwb, etb, wb, linv, out, bf,
                  cl, cb_idx):
    """A free body with constant external torque and no elements: its block in registers.

    (a + h/2 (d + Z)) w+ = a w + etaf + h/2 (R + M + 2 Z w_in), a = I + eta Z, with
    R = M - (d + Z) w + 2 Z w_in substituted: one multiply-add per step on the critical path."""
    o_body, o_sht, o_shw, o_elf, o_elct, o_env, o_energy = out
    i = cb_idx[cl[c, C_B0]]
    hh = 0.5 * h
    invh = 1.0 / h
    inv = linv[cl[c, C_INV_OFF]]
    inertia = bf[i, B_INERTIA]
    etaz = bf[i, B_ETAZ]
    a = inertia + etaz
    d = bf[i, B_DAMPING]
    dz = d + bf[i, B_ZSUM]
    inv_a = bf[i, B_INV_A]
    mt = bf[i, B_MCONST]
    alpha = inv * (a - hh * dz)
    th = bs[i, S_THETA]
    w = bs[i, S_OMEGA]
    r = bs[i, S_RLAST]
    mlast = bs[i, S_MLAST]
    work = acc[c, A_WORK]
    damp = acc[c, A_DAMP_BODY]
    eta = acc[c, A_ETA]
    rem = rem0
    oc = o0  # index of the next output sample
    zw_prev = scr[i, W_ZW2]  # the forcing of the step before (kept between blocks)
    # energy terms that are identically zero for this body are skipped (constant flags:
    # every step does the same arithmetic, whatever the block length); R and the
    # acceleration only where they are output and at the block's end
    has_work = mt != 0.0 or mlast != 0.0
    has_damp = d != 0.0
    has_eta = etaz != 0.0
    ef = 0.0
    zw = zw_prev
    zw_i, et_i, wb_i = _body_rows(i, zwb, etb, wb)
    for k in range(nk):
        zw = zw_i[k]
        if has_eta:
            ef = et_i[k]
        if n + k == 0:  # R at t = 0 comes from initialize()
            w1 = (a * w + ef + hh * (r + mt + zw)) * inv
        else:
            w1 = alpha * w + inv * (ef + hh * (2.0 * mt + zw_prev + zw))
        zw_prev = zw
        if has_work:
            work += hh * (mlast * w + mt * w1)
        if has_damp:
            damp += hh * d * (w * w + w1 * w1)
        if has_eta:
            eta -= 0.5 * (w + w1) * (etaz * (w1 - w) - ef)
        th += hh * (w + w1)
        wb_i[k] = w1
        w = w1
        mlast = mt
        rem -= 1
        if rem == 0:
            rem = every
            o = oc
            oc += 1
            o_body[o, i, 0] = th
            o_body[o, i, 1] = w
            o_body[o, i, 2] = (mt - dz * w + zw + ef * invh) * inv_a
            o_energy[o, 0] += work
            o_energy[o, 1] += 0.5 * inertia * w * w
            o_energy[o, 4] += damp
            o_energy[o, 5] += acc[c, A_DAMP_ELEM]
            o_energy[o, 6] += acc[c, A_PARAM]
            o_energy[o, 7] += eta
    r = mt - dz * w + zw
    ac = (r + ef * invh) * inv_a
    scr[i, W_ZW2] = zw_prev
    bs[i, S_THETA] = th
    bs[i, S_OMEGA] = w
    bs[i, S_RLAST] = r
    bs[i, S_MLAST] = mlast
    bs[i, S_ACC] = ac
    acc[c, A_WORK] = work
    acc[c, A_DAMP_BODY] = damp
    acc[c, A_ETA] = eta
    return math.isfinite(w)


@njit(cache=True, inline="always", error_model="numpy")
def _pair_block(c, n, nk, rem0, o0, every, h, bs, escr, scr, st, acc, zwb, etb, wb, linv, out,
                bf, bi, ei, lel, cl, ce_idx, ns):
    """Two free bodies joined by one linear element, constant external torques: the block
    in registers, as the closed-form step of _linear_step rewritten as a 3-state
    recurrence.

    With G = (ga, -gb), the twist s = G.theta, u = (w_a, w_b) and R eliminated (R_n = M
    - Dz u_n + zw_{n-1} - G f_n), the trapezoidal step reads u+ = L (P u + q s + F), s+ = s
    + h/2 G.(u + u+), with P = A - h/2 Dz - (h/2 c + h^2/4 k) G G^T, q = -h k G and the
    forcing F = h/2 (2 M + zw_{n-1} + zw_n) + etaf. Substituted, (u+, s+) = T (u, s) + S F:
    each new state is three products and a forcing term away from the old one (the
    forcing, the angles, the element force and every energy are off that critical path).
    The twist is a state of its own (kept in escr between blocks): the element force comes
    from it, not from the difference of two large angles."""
    o_body, o_sht, o_shw, o_elf, o_elct, o_env, o_energy = out
    e = ce_idx[cl[c, C_E0]]
    ia = ei[e, E_A]
    ib = ei[e, E_B]
    la = bi[ia, B_LOCAL]
    lb = bi[ib, B_LOCAL]
    o = cl[c, C_INV_OFF]
    l_aa = linv[o + 2 * la + la]
    l_ab = linv[o + 2 * la + lb]
    l_ba = linv[o + 2 * lb + la]
    l_bb = linv[o + 2 * lb + lb]
    hh = 0.5 * h
    invh = 1.0 / h
    kk = lel[e, L_K]
    ce = lel[e, L_C]
    ga = lel[e, L_GA]
    gb = lel[e, L_GB]
    scale = lel[e, L_SCALE]
    gear = lel[e, L_GEAR] != 0.0
    ina = bf[ia, B_INERTIA]
    inb = bf[ib, B_INERTIA]
    eza = bf[ia, B_ETAZ]
    ezb = bf[ib, B_ETAZ]
    da = bf[ia, B_DAMPING]
    db = bf[ib, B_DAMPING]
    dza = da + bf[ia, B_ZSUM]
    dzb = db + bf[ib, B_ZSUM]
    iva = bf[ia, B_INV_A]
    ivb = bf[ib, B_INV_A]
    mta = bf[ia, B_MCONST]
    mtb = bf[ib, B_MCONST]
    # the recurrence's constants (P, q as in the docstring; T = [[m, q], [au, as]])
    c2 = hh * ce + hh * hh * kk
    p_aa = ina + eza - hh * dza - c2 * ga * ga
    p_ab = c2 * ga * gb
    p_bb = inb + ezb - hh * dzb - c2 * gb * gb
    qa = -h * kk * ga
    qb = h * kk * gb
    m_aa = l_aa * p_aa + l_ab * p_ab
    m_ab = l_aa * p_ab + l_ab * p_bb
    m_ba = l_ba * p_aa + l_bb * p_ab
    m_bb = l_ba * p_ab + l_bb * p_bb
    q_a = l_aa * qa + l_ab * qb
    q_b = l_ba * qa + l_bb * qb
    as_ = 1.0 + hh * (ga * q_a - gb * q_b)
    au_a = hh * (ga + ga * m_aa - gb * m_ba)
    au_b = hh * (ga * m_ab - gb * m_bb - gb)
    sf_a = hh * (ga * l_aa - gb * l_ba)
    sf_b = hh * (ga * l_ab - gb * l_bb)
    m2a = 2.0 * mta
    m2b = 2.0 * mtb
    tha = bs[ia, S_THETA]
    wa = bs[ia, S_OMEGA]
    ra = bs[ia, S_RLAST]
    ma = bs[ia, S_MLAST]
    thb = bs[ib, S_THETA]
    wbb = bs[ib, S_OMEGA]
    rb = bs[ib, S_RLAST]
    mb = bs[ib, S_MLAST]
    if n == 0:  # R at t = 0 comes from initialize(): the forcing "of the step before"
        tw = ga * tha - gb * thb
        f = kk * tw + ce * (ga * wa - gb * wbb)
        zpa = ra - mta + dza * wa + ga * f
        zpb = rb - mtb + dzb * wbb - gb * f
    else:
        tw = escr[e, X_S]
        zpa = scr[ia, W_ZW2]
        zpb = scr[ib, W_ZW2]
    # energy terms that are identically zero for this pair are skipped (constant flags:
    # every step does the same arithmetic, whatever the block length)
    has_work = mta != 0.0 or mtb != 0.0 or ma != 0.0 or mb != 0.0
    has_damp = da != 0.0 or db != 0.0
    has_eta = eza != 0.0 or ezb != 0.0
    work = acc[c, A_WORK]
    damp = acc[c, A_DAMP_BODY]
    eta = acc[c, A_ETA]
    dele = acc[c, A_DAMP_ELEM]
    s = ns + e
    s_sum = st[s, ST_SUM]
    s_sq = st[s, ST_SQ]
    s_lo = st[s, ST_LO]
    s_hi = st[s, ST_HI]
    pd_prev = escr[e, X_PD]
    f = escr[e, X_F]
    fe = escr[e, X_FE]
    pd = pd_prev
    zwa = zpa
    zwo = zpb
    efa = 0.0
    efb = 0.0
    rem = rem0
    oc = o0  # index of the next output sample
    zw_ia, et_ia, wb_ia = _body_rows(ia, zwb, etb, wb)
    zw_ib, et_ib, wb_ib = _body_rows(ib, zwb, etb, wb)
    for k in range(nk):
        zwa = zw_ia[k]
        zwo = zw_ib[k]
        fa_ = hh * (m2a + zpa + zwa)
        fb_ = hh * (m2b + zpb + zwo)
        if has_eta:
            efa = et_ia[k]
            efb = et_ib[k]
            fa_ += efa
            fb_ += efb
        wa1 = (m_aa * wa + m_ab * wbb) + (q_a * tw + (l_aa * fa_ + l_ab * fb_))
        wb1 = (m_ba * wa + m_bb * wbb) + (q_b * tw + (l_ba * fa_ + l_bb * fb_))
        tw = (au_a * wa + au_b * wbb) + (as_ * tw + (sf_a * fa_ + sf_b * fb_))
        v = ga * wa1 - gb * wb1
        fe = kk * tw
        f = fe + ce * v
        if has_work:
            work += hh * (ma * wa + mta * wa1) + hh * (mb * wbb + mtb * wb1)
        if has_damp:
            damp += hh * da * (wa * wa + wa1 * wa1) + hh * db * (wbb * wbb + wb1 * wb1)
        if has_eta:
            eta -= (0.5 * (wa + wa1) * (eza * (wa1 - wa) - efa)
                    + 0.5 * (wbb + wb1) * (ezb * (wb1 - wbb) - efb))
        pd = ce * v * v
        dele += hh * (pd_prev + pd)
        pd_prev = pd
        tha += hh * (wa + wa1)
        thb += hh * (wbb + wb1)
        x = f * scale
        s_sum += x
        s_sq += x * x
        if x > s_hi:
            s_hi = x
        if x < s_lo:
            s_lo = x
        wb_ia[k] = wa1
        wb_ib[k] = wb1
        wa = wa1
        wbb = wb1
        zpa = zwa
        zpb = zwo
        ma = mta
        mb = mtb
        rem -= 1
        if rem == 0:
            rem = every
            q = oc
            oc += 1
            ra = mta - dza * wa + zwa - ga * f
            rb = mtb - dzb * wbb + zwo + gb * f
            o_body[q, ia, 0] = tha
            o_body[q, ia, 1] = wa
            o_body[q, ia, 2] = (ra + efa * invh) * iva
            o_body[q, ib, 0] = thb
            o_body[q, ib, 1] = wbb
            o_body[q, ib, 2] = (rb + efb * invh) * ivb
            o_elf[q, e] = x
            o_elct[q, e] = (1 if fe > 0.0 else (-1 if fe < 0.0 else 0)) if gear else 1
            s_lo, s_hi = _emit_envelope(o_env, st, q, s, s_lo, s_hi)
            o_energy[q, 0] += work
            o_energy[q, 1] += 0.5 * ina * wa * wa + 0.5 * inb * wbb * wbb
            o_energy[q, 3] += 0.5 * fe * fe / kk if kk > 0.0 else 0.0
            o_energy[q, 4] += damp
            o_energy[q, 5] += dele
            o_energy[q, 6] += acc[c, A_PARAM]
            o_energy[q, 7] += eta
    ra = mta - dza * wa + zwa - ga * f
    rb = mtb - dzb * wbb + zwo + gb * f
    aca = (ra + efa * invh) * iva
    acb = (rb + efb * invh) * ivb
    bs[ia, S_THETA] = tha
    bs[ia, S_OMEGA] = wa
    bs[ia, S_RLAST] = ra
    bs[ia, S_MLAST] = ma
    bs[ia, S_ACC] = aca
    bs[ib, S_THETA] = thb
    bs[ib, S_OMEGA] = wbb
    bs[ib, S_RLAST] = rb
    bs[ib, S_MLAST] = mb
    bs[ib, S_ACC] = acb
    scr[ia, W_ZW2] = zpa
    scr[ib, W_ZW2] = zpb
    acc[c, A_WORK] = work
    acc[c, A_DAMP_BODY] = damp
    acc[c, A_ETA] = eta
    acc[c, A_DAMP_ELEM] = dele
    st[s, ST_SUM] = s_sum
    st[s, ST_SQ] = s_sq
    st[s, ST_LO] = s_lo
    st[s, ST_HI] = s_hi
    escr[e, X_S] = tw
    escr[e, X_F] = f
    escr[e, X_FE] = fe
    escr[e, X_V] = 0.5 * fe * fe / kk if kk > 0.0 else 0.0
    escr[e, X_PD] = pd
    escr[e, X_PD_PREV] = pd
    ct = (1.0 if fe > 0.0 else (-1.0 if fe < 0.0 else 0.0)) if gear else 1.0
    escr[e, X_CT] = ct
    escr[e, X_CT_PREV] = ct
    return math.isfinite(wa) and math.isfinite(wbb)


@njit(cache=True, inline="always", error_model="numpy")
def _body_terms(i, th, th1, w1, h, zw, bf, bi, tf, ti, tqs, harm, btq):
    """(R(t1), dR/dw+, M(t1), a, dM/dw+) of body i at the trial speed w1 (angles th ->
    th1): the terms of _eval_cluster for one body; a = I(theta_bar) + eta Z."""
    irec_b = crank_inertia(bf, i, 0.5 * (th + th1))
    _, direc1 = crank_terms(bf, i, th1)
    mt, dmt = body_torque(i, th1, w1, h, bi, tf, ti, tqs, harm, btq)
    d = bf[i, B_DAMPING]
    z = bf[i, B_ZSUM]
    r1 = mt - d * w1 - 0.5 * direc1 * w1 * w1 - z * w1 + zw
    dr1 = dmt - d - direc1 * w1 - z
    return r1, dr1, mt, bf[i, B_INERTIA] + irec_b + bf[i, B_ETAZ], dmt


@njit(cache=True, error_model="numpy", _nrt=False, nogil=True)
def _newton_single_block(c, n, nk, rem0, o0, every, h, state, out, model):
    """One free body without elements, non-linear torques or a crank: Newton per step
    (the arithmetic of _newton_step for m = 1) with the state in registers.

    Returns (status, residual evaluations, step of a failure)."""
    (bs, wav, es, eslot, escr, gc, st, acc, scr, resid, jac, tqs, linv, winb, zwb, etb,
     wb) = state
    (bf, bi, sf, si, ef, ei, lel, tf, ti, tab, harm, btq, cl, cb_idx, ce_idx, eni, enf) = model
    o_body, o_sht, o_shw, o_elf, o_elct, o_env, o_energy = out
    i = cb_idx[cl[c, C_B0]]
    hh = 0.5 * h
    invh = 1.0 / h
    inertia = bf[i, B_INERTIA]
    etaz = bf[i, B_ETAZ]
    d = bf[i, B_DAMPING]
    th = bs[i, S_THETA]
    w = bs[i, S_OMEGA]
    r = bs[i, S_RLAST]
    mlast = bs[i, S_MLAST]
    ac = bs[i, S_ACC]
    work = acc[c, A_WORK]
    damp = acc[c, A_DAMP_BODY]
    eta = acc[c, A_ETA]
    evals = 0
    rem = rem0
    oc = o0  # index of the next output sample
    # a crank's R carried to first order would miss its I'' term: no early acceptance
    smooth = bf[i, B_HAS_CRANK] == 0.0
    zw_i, et_i, wb_i = _body_rows(i, zwb, etb, wb)
    for k in range(nk):
        s = n + k
        _torque_time(c, (s + 1) * h, bi, tf, ti, tab, tqs, btq, cl, cb_idx)
        zw = zw_i[k]
        ef = et_i[k]
        w1 = w + h * ac
        it = 0
        err_prev = np.inf
        while True:
            th1 = th + hh * (w + w1)
            r1, dr1, mt, a, dmt = _body_terms(i, th, th1, w1, h, zw, bf, bi, tf, ti, tqs, harm,
                                              btq)
            it += 1
            dw = -(a * (w1 - w) - ef - hh * (r + r1)) / (a - hh * dr1)
            w1 += dw
            err = abs(dw) / (1.0 + abs(w1))
            if err < NEWTON_TOL:
                break
            if smooth and err < NEWTON_ACCEPT:  # converged to ~err^2: carry R, M to w1
                r1 += dr1 * dw
                mt += dmt * dw
                break
            if it >= 3 and err < NEWTON_STALL and err > 0.5 * err_prev:
                break
            err_prev = err
            if it > NEWTON_MAXITER or not math.isfinite(err):
                return NEWTON_FAILED, evals + it, s
        evals += it
        work += hh * (mlast * w + mt * w1)
        damp += hh * d * (w * w + w1 * w1)
        eta -= 0.5 * (w + w1) * (etaz * (w1 - w) - ef)
        th1 = th + hh * (w + w1)
        if bf[i, B_HAS_CRANK] == 0.0:
            ac = (r1 + ef * invh) * bf[i, B_INV_A]
        else:
            ac = (r1 + ef * invh) / (inertia + crank_inertia(bf, i, th1) + etaz)
        th = th1
        w = w1
        r = r1
        mlast = mt
        wb_i[k] = w
        rem -= 1
        if rem == 0:
            rem = every
            o = oc
            oc += 1
            o_body[o, i, 0] = th
            o_body[o, i, 1] = w
            o_body[o, i, 2] = ac
            o_energy[o, 0] += work
            o_energy[o, 1] += 0.5 * (inertia + crank_inertia(bf, i, th)) * w * w
            o_energy[o, 4] += damp
            o_energy[o, 5] += acc[c, A_DAMP_ELEM]
            o_energy[o, 6] += acc[c, A_PARAM]
            o_energy[o, 7] += eta
            if not math.isfinite(w):
                return NOT_FINITE, evals, s + 1
    bs[i, S_THETA] = th
    bs[i, S_OMEGA] = w
    bs[i, S_RLAST] = r
    bs[i, S_MLAST] = mlast
    bs[i, S_ACC] = ac
    acc[c, A_WORK] = work
    acc[c, A_DAMP_BODY] = damp
    acc[c, A_ETA] = eta
    return OK, evals, 0


@njit(cache=True, error_model="numpy", _nrt=False, nogil=True)
def _newton_pair_block(c, n, nk, rem0, o0, every, h, state, out, model, ns):
    """Two free bodies joined by one element, non-linear: Newton per step (the arithmetic
    of _newton_step for m = 2) with the state in registers.

    Returns (status, residual evaluations, step of a failure)."""
    (bs, wav, es, eslot, escr, gc, st, acc, scr, resid, jac, tqs, linv, winb, zwb, etb,
     wb) = state
    (bf, bi, sf, si, ef, ei, lel, tf, ti, tab, harm, btq, cl, cb_idx, ce_idx, eni, enf) = model
    o_body, o_sht, o_shw, o_elf, o_elct, o_env, o_energy = out
    e = ce_idx[cl[c, C_E0]]
    code = ei[e, E_CODE]
    ia = ei[e, E_A]
    ib = ei[e, E_B]
    hh = 0.5 * h
    invh = 1.0 / h
    scale = lel[e, L_SCALE]
    backlash = lel[e, L_GEAR] == 2.0
    mesh = code == EL_GEAR_CODE and ef[e, 1] != 0.0  # a mesh with stiffness variation
    # early acceptance (NEWTON_ACCEPT) only for force laws without kinks or steep
    # regularisations (not gears, not dry friction) between bodies without cranks
    smooth = ((code == 0 or code == 1 or code == 4) and bf[ia, B_HAS_CRANK] == 0.0
              and bf[ib, B_HAS_CRANK] == 0.0)
    x0 = 0.0
    s0 = 0.0
    c0 = 1.0
    ina = bf[ia, B_INERTIA]
    inb = bf[ib, B_INERTIA]
    eza = bf[ia, B_ETAZ]
    ezb = bf[ib, B_ETAZ]
    da = bf[ia, B_DAMPING]
    db = bf[ib, B_DAMPING]
    tha = bs[ia, S_THETA]
    wa = bs[ia, S_OMEGA]
    ra = bs[ia, S_RLAST]
    ma = bs[ia, S_MLAST]
    aca = bs[ia, S_ACC]
    thb = bs[ib, S_THETA]
    wbb = bs[ib, S_OMEGA]
    rb = bs[ib, S_RLAST]
    mb = bs[ib, S_MLAST]
    acb = bs[ib, S_ACC]
    work = acc[c, A_WORK]
    damp = acc[c, A_DAMP_BODY]
    eta = acc[c, A_ETA]
    dele = acc[c, A_DAMP_ELEM]
    par = acc[c, A_PARAM]
    s_ = ns + e
    s_sum = st[s_, ST_SUM]
    s_sq = st[s_, ST_SQ]
    s_lo = st[s_, ST_LO]
    s_hi = st[s_, ST_HI]
    pd_prev = escr[e, X_PD_PREV]
    dv_prev = escr[e, X_DV_PREV]
    ct_prev = escr[e, X_CT_PREV]
    f = escr[e, X_F]
    fe = escr[e, X_FE]
    ct = escr[e, X_CT]
    ve = escr[e, X_V]
    pd = escr[e, X_PD]
    dv = escr[e, X_DV]
    impacts = 0
    gaps = 0
    evals = 0
    rem = rem0
    oc = o0  # index of the next output sample
    zw_ia, et_ia, wb_ia = _body_rows(ia, zwb, etb, wb)
    zw_ib, et_ib, wb_ib = _body_rows(ib, zwb, etb, wb)
    for k in range(nk):
        s = n + k
        _torque_time(c, (s + 1) * h, bi, tf, ti, tab, tqs, btq, cl, cb_idx)
        zwa = zw_ia[k]
        zwo = zw_ib[k]
        efa = et_ia[k]
        efb = et_ib[k]
        wa1 = wa + h * aca
        wb1 = wbb + h * acb
        if mesh:  # the mesh angle's sin and cos at the predictor, once per step
            x0 = ef[e, 2] * (tha + hh * (wa + wa1)) + ef[e, 3]
            s0 = math.sin(x0)
            c0 = math.cos(x0)
        it = 0
        err_prev = np.inf
        while True:
            tha1 = tha + hh * (wa + wa1)
            thb1 = thb + hh * (wbb + wb1)
            r1a, dra, mta, a_a, dmta = _body_terms(ia, tha, tha1, wa1, h, zwa, bf, bi, tf, ti,
                                                   tqs, harm, btq)
            r1b, drb, mtb, a_b, dmtb = _body_terms(ib, thb, thb1, wb1, h, zwo, bf, bi, tf, ti,
                                                   tqs, harm, btq)
            if mesh:
                f, fe, fd, fv, ga, gb, ve, dve, ctn = gear_force(ef, e, tha1, thb1, wa1, wb1,
                                                                 x0, s0, c0)
            else:
                f, fe, fd, fv, ga, gb, ve, dve, ctn = element_force(code, ef, e, tha1, thb1,
                                                                    wa1, wb1)
            it += 1
            kk = fd * hh + fv
            r1a -= ga * f
            r1b += gb * f
            res_a = a_a * (wa1 - wa) - efa - hh * (ra + r1a)
            res_b = a_b * (wb1 - wbb) - efb - hh * (rb + r1b)
            j_aa = a_a - hh * dra + hh * ga * ga * kk
            j_bb = a_b - hh * drb + hh * gb * gb * kk
            j_ab = -hh * ga * gb * kk
            idet = 1.0 / (j_aa * j_bb - j_ab * j_ab)
            dwa = (j_ab * res_b - j_bb * res_a) * idet
            dwb = (j_ab * res_a - j_aa * res_b) * idet
            wa1 += dwa
            wb1 += dwb
            err = abs(dwa) / (1.0 + abs(wa1))
            eb = abs(dwb) / (1.0 + abs(wb1))
            if not (eb <= err):
                err = eb
            if err < NEWTON_TOL:
                break
            if smooth and err < NEWTON_ACCEPT:  # converged to ~err^2: carry f to the speeds
                dva = ga * dwa - gb * dwb  # change of the relative speed
                dfe = fd * hh * dva
                ve += fe * hh * dva
                fe += dfe
                df = kk * dva
                f += df
                r1a += dra * dwa - ga * df
                r1b += drb * dwb + gb * df
                mta += dmta * dwa
                mtb += dmtb * dwb
                break
            if it >= 3 and err < NEWTON_STALL and err > 0.5 * err_prev:
                break
            err_prev = err
            if it > NEWTON_MAXITER or not math.isfinite(err):
                return NEWTON_FAILED, evals + it, s
        evals += it
        ct = float(ctn)
        dv = dve * wa1
        pd = (f - fe) * (ga * wa1 - gb * wb1)
        # bodies (as _update_bodies)
        work += hh * (ma * wa + mta * wa1) + hh * (mb * wbb + mtb * wb1)
        damp += hh * da * (wa * wa + wa1 * wa1) + hh * db * (wbb * wbb + wb1 * wb1)
        eta -= (0.5 * (wa + wa1) * (eza * (wa1 - wa) - efa)
                + 0.5 * (wbb + wb1) * (ezb * (wb1 - wbb) - efb))
        tha1 = tha + hh * (wa + wa1)
        thb1 = thb + hh * (wbb + wb1)
        if bf[ia, B_HAS_CRANK] == 0.0:
            aca = (r1a + efa * invh) * bf[ia, B_INV_A]
        else:
            aca = (r1a + efa * invh) / (ina + crank_inertia(bf, ia, tha1) + eza)
        if bf[ib, B_HAS_CRANK] == 0.0:
            acb = (r1b + efb * invh) * bf[ib, B_INV_A]
        else:
            acb = (r1b + efb * invh) / (inb + crank_inertia(bf, ib, thb1) + ezb)
        tha = tha1
        thb = thb1
        wa = wa1
        wbb = wb1
        ra = r1a
        rb = r1b
        ma = mta
        mb = mtb
        wb_ia[k] = wa
        wb_ib[k] = wbb
        # element (as _after_elements)
        dele += hh * (pd_prev + pd)
        par += hh * (dv_prev + dv)
        pd_prev = pd
        dv_prev = dv
        if backlash:
            if ct != 0.0 and ct_prev == 0.0:
                impacts += 1
            if ct == 0.0:
                gaps += 1
        ct_prev = ct
        x = f * scale
        s_sum += x
        s_sq += x * x
        if x > s_hi:
            s_hi = x
        if x < s_lo:
            s_lo = x
        rem -= 1
        if rem == 0:
            rem = every
            q = oc
            oc += 1
            o_body[q, ia, 0] = tha
            o_body[q, ia, 1] = wa
            o_body[q, ia, 2] = aca
            o_body[q, ib, 0] = thb
            o_body[q, ib, 1] = wbb
            o_body[q, ib, 2] = acb
            o_elf[q, e] = x
            o_elct[q, e] = int(ct)
            s_lo, s_hi = _emit_envelope(o_env, st, q, s_, s_lo, s_hi)
            o_energy[q, 0] += work
            o_energy[q, 1] += (0.5 * (ina + crank_inertia(bf, ia, tha)) * wa * wa
                               + 0.5 * (inb + crank_inertia(bf, ib, thb)) * wbb * wbb)
            o_energy[q, 3] += ve
            o_energy[q, 4] += damp
            o_energy[q, 5] += dele
            o_energy[q, 6] += par
            o_energy[q, 7] += eta
            if not (math.isfinite(wa) and math.isfinite(wbb)):
                return NOT_FINITE, evals, s + 1
    bs[ia, S_THETA] = tha
    bs[ia, S_OMEGA] = wa
    bs[ia, S_RLAST] = ra
    bs[ia, S_MLAST] = ma
    bs[ia, S_ACC] = aca
    bs[ib, S_THETA] = thb
    bs[ib, S_OMEGA] = wbb
    bs[ib, S_RLAST] = rb
    bs[ib, S_MLAST] = mb
    bs[ib, S_ACC] = acb
    acc[c, A_WORK] = work
    acc[c, A_DAMP_BODY] = damp
    acc[c, A_ETA] = eta
    acc[c, A_DAMP_ELEM] = dele
    acc[c, A_PARAM] = par
    st[s_, ST_SUM] = s_sum
    st[s_, ST_SQ] = s_sq
    st[s_, ST_LO] = s_lo
    st[s_, ST_HI] = s_hi
    escr[e, X_F] = f
    escr[e, X_FE] = fe
    escr[e, X_CT] = ct
    escr[e, X_V] = ve
    escr[e, X_PD] = pd
    escr[e, X_DV] = dv
    escr[e, X_PD_PREV] = pd_prev
    escr[e, X_DV_PREV] = dv_prev
    escr[e, X_CT_PREV] = ct_prev
    gc[e, G_IMPACTS] += impacts
    gc[e, G_GAP] += gaps
    return OK, evals, 0


@njit(cache=True, error_model="numpy", _nrt=False, nogil=True)
def _generic_block(c, n, nk, rem0, o0, every, h, state, out, model, ns):
    """Any other cluster, step by step: the closed-form linear step with the inverse
    Jacobian, or Newton (compiled on its own, not inlined).

    Returns (status, residual evaluations, step of a failure)."""
    (bs, wav, es, eslot, escr, gc, st, acc, scr, resid, jac, tqs, linv, winb, zwb, etb,
     wb) = state
    (bf, bi, sf, si, ef, ei, lel, tf, ti, tab, harm, btq, cl, cb_idx, ce_idx, eni, enf) = model
    b0 = cl[c, C_B0]
    m = cl[c, C_B1] - b0
    evals = 0
    linear = cl[c, C_LINEAR] == 1
    rem = rem0
    for k in range(nk):
        s = n + k
        for p in range(b0, b0 + m):
            i = cb_idx[p]
            scr[i, W_ZW2] = zwb[i, k]
            scr[i, W_ETAF] = etb[i, k]
        if m > 0:
            _torque_time(c, (s + 1) * h, bi, tf, ti, tab, tqs, btq, cl, cb_idx)
            if linear:
                _linear_step(c, h, bs, scr, resid, escr, bf, bi, tf, ti, tqs, harm, btq,
                             ei, lel, cl, cb_idx, ce_idx, linv)
                evals += 1
            else:
                it = _newton_step(c, h, bs, scr, resid, jac, escr, bf, bi, ef, ei, tf, ti,
                                  tqs, harm, btq, cl, cb_idx, ce_idx)
                if it < 0:
                    return NEWTON_FAILED, evals, s
                evals += it
            _update_bodies(c, h, bs, scr, acc, bf, cl, cb_idx)
        for p in range(b0, b0 + m):
            i = cb_idx[p]
            wb[i, k] = bs[i, S_OMEGA]
        _after_elements(c, h, escr, gc, st, acc, ef, ei, lel, cl, ce_idx, ns)
        rem -= 1
        if rem == 0:
            rem = every
            _cluster_output(c, (s + 1) // every, bs, escr, st, acc, out, bf, lel, cl,
                            cb_idx, ce_idx, ns)
            for p in range(b0, b0 + m):
                if not math.isfinite(bs[cb_idx[p], S_OMEGA]):
                    return NOT_FINITE, evals, s + 1
    return OK, evals, 0


@njit(cache=True, inline="always", error_model="numpy")
def _cluster_block(c, n, nk, rem0, o0, every, h, state, out, model, ns):
    """Advance cluster c from step n by nk steps (rem0: steps to the next output sample);
    the arriving waves are in winb/zwb/etb, the new speeds go to wb.

    Returns (status, residual evaluations, step of a failure)."""
    (bs, wav, es, eslot, escr, gc, st, acc, scr, resid, jac, tqs, linv, winb, zwb, etb,
     wb) = state
    (bf, bi, sf, si, ef, ei, lel, tf, ti, tab, harm, btq, cl, cb_idx, ce_idx, eni, enf) = model
    b0 = cl[c, C_B0]
    m = cl[c, C_B1] - b0
    kind = cl[c, C_KIND]
    if kind == KIND_SIMPLE:
        if not _simple_block(c, n, nk, rem0, o0, every, h, bs, scr, acc, zwb, etb, wb, linv,
                             out, bf, cl, cb_idx):
            return NOT_FINITE, nk, n + nk
        return OK, nk, 0
    if kind == KIND_PAIR:
        if not _pair_block(c, n, nk, rem0, o0, every, h, bs, escr, scr, st, acc, zwb, etb, wb,
                           linv, out, bf, bi, ei, lel, cl, ce_idx, ns):
            return NOT_FINITE, nk, n + nk
        return OK, nk, 0
    if kind == KIND_NSINGLE:
        return _newton_single_block(c, n, nk, rem0, o0, every, h, state, out, model)
    if kind == KIND_NPAIR:
        return _newton_pair_block(c, n, nk, rem0, o0, every, h, state, out, model, ns)
    return _generic_block(c, n, nk, rem0, o0, every, h, state, out, model, ns)


@njit(cache=True, inline="always", error_model="numpy")
def _shaft_energy(j, slot, h, wav, sf, si):
    """Stored energy [J] of shaft j when step n is in ring slot: Z * int_0^tau (u^2 + v^2)
    ds over the delay lines (trapezoid over the samples n, n-1, .., n-mm, then the
    fractional end; the sum in four interleaved partial sums)."""
    bl = si[j, SH_LEN]
    uo = si[j, SH_UOFF] + slot + bl  # the mirrored copy: mm + 1 samples back never wrap
    vo = si[j, SH_VOFF] + slot + bl
    d = sf[j, SH_DELAY]
    mm = int(math.floor(d))
    # 1-D views of the samples n - mm .. n, indexed by range variables (no negative-index
    # fix-ups in the loop)
    uu = wav[uo - mm:uo + 1]
    vv = wav[vo - mm:vo + 1]
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    a3 = 0.0
    nq = mm + 1
    n4 = nq - nq % 4
    for q in range(0, n4, 4):
        a0 += uu[q] * uu[q] + vv[q] * vv[q]
        a1 += uu[q + 1] * uu[q + 1] + vv[q + 1] * vv[q + 1]
        a2 += uu[q + 2] * uu[q + 2] + vv[q + 2] * vv[q + 2]
        a3 += uu[q + 3] * uu[q + 3] + vv[q + 3] * vv[q + 3]
    for q in range(n4, nq):
        a0 += uu[q] * uu[q] + vv[q] * vv[q]
    first = uu[mm] * uu[mm] + vv[mm] * vv[mm]
    last = uu[0] * uu[0] + vv[0] * vv[0]
    sacc = ((a0 + a1) + (a2 + a3)) - 0.5 * (first + last)
    frac = d - mm
    if frac > 0.0:
        ue = frac * wav[uo - mm - 1] + (1.0 - frac) * uu[0]
        ve = frac * wav[vo - mm - 1] + (1.0 - frac) * vv[0]
        sacc += 0.5 * frac * (last + ue * ue + ve * ve)
    return sf[j, SH_Z] * h * sacc


@njit(cache=True, inline="always", error_model="numpy")
def _shaft_sample(j, slot, h, wav, sf, si):
    """(mid-span torque [N m], stored energy [J]) of shaft j when step n is in ring slot."""
    bl = si[j, SH_LEN]
    uo = si[j, SH_UOFF]
    vo = si[j, SH_VOFF]
    z = sf[j, SH_Z]
    p0 = slot - si[j, SH_MID_K]
    if p0 < 0:
        p0 += bl
    c0 = sf[j, SH_MID_C0]
    c1 = sf[j, SH_MID_C1]
    torque = z * (c0 * wav[uo + p0] + c1 * wav[uo + p0 + 1]
                  - c0 * wav[vo + p0] - c1 * wav[vo + p0 + 1])
    return torque, _shaft_energy(j, slot, h, wav, sf, si)


@njit(cache=True, inline="always", error_model="numpy")
def _block_departures(p0, p1, nk, rem0, o0, every, h, wav, es, eslot, eni, winb, wb, o_shw):
    """Departing waves u_out = omega - w_in of shaft ends p0 .. p1 - 1 (one cluster's) for
    its block (wb: the bodies' new speeds per step; its last row is zero, for fixed bodies)
    into their rings; the wave integrals and their output samples (o0: index of the
    block's first output sample, rem0 steps into the block)."""
    hh = 0.5 * h
    for p in range(p0, p1):
        i = eni[p, EN_LOCAL]
        bl = eni[p, EN_LEN]
        wr = eni[p, EN_WR]
        j = eni[p, EN_SHAFT]
        col = 2 + eni[p, EN_SIDE]
        slot = eslot[p]
        # 1-D views; the ring index unsigned (no negative-index fix-ups in the loop)
        ring = wav[wr:wr + 2 * bl]
        wbi = wb[i]
        wi = winb[p]
        ubl = np.uint64(bl)
        prev = ring[slot]
        integ = es[p, ES_INT]
        rem = rem0
        o = o0
        s1 = np.uint64(slot + 1)
        for k in range(nk):
            out = wbi[k] - wi[k]
            integ += hh * (prev + out)
            prev = out
            q = s1 + np.uint64(k)
            if q >= ubl:
                q -= ubl
            ring[q] = out
            ring[q + ubl] = out
            rem -= 1
            if rem == 0:
                rem = every
                o_shw[o, j, col] = integ
                o += 1
        slot += nk
        if slot >= bl:
            slot -= bl
        eslot[p] = slot
        es[p, ES_INT] = integ
        es[p, ES_WIN] = wi[nk - 1]


@njit(cache=True, inline="always", error_model="numpy")
def _shaft_stats(j, slot, nk, rem0, o0, every, h, wav, st, out, sf, si):
    """Shaft j's mid-span torque statistics and output samples (departing waves, stored
    energy) for its steps n + 1 .. n + nk (slot: its rings' slot of step n; both ends
    have reached n + nk: the rings hold those steps). Returns the slot of n + nk."""
    o_body, o_sht, o_shw, o_elf, o_elct, o_env, o_energy = out
    bl = si[j, SH_LEN]
    ru = wav[si[j, SH_UOFF]:si[j, SH_UOFF] + 2 * bl]  # 1-D views of the doubled rings
    rv = wav[si[j, SH_VOFF]:si[j, SH_VOFF] + 2 * bl]
    z = sf[j, SH_Z]
    zc0 = z * sf[j, SH_MID_C0]
    zc1 = z * sf[j, SH_MID_C1]
    s_sum = st[j, ST_SUM]
    s_sq = st[j, ST_SQ]
    s_lo = st[j, ST_LO]
    s_hi = st[j, ST_HI]
    # step n + 1 onwards: consecutive in the doubled ring (no wrap inside the block)
    s1 = slot + 1
    if s1 == bl:
        s1 = 0
    p0 = s1 - si[j, SH_MID_K]
    if p0 < 0:
        p0 += bl
    u = ru[p0:p0 + nk + 1]
    v = rv[p0:p0 + nk + 1]
    rem = rem0
    o = o0
    for k in range(nk):
        x = zc0 * (u[k] - v[k]) + zc1 * (u[k + 1] - v[k + 1])
        s_sum += x
        s_sq += x * x
        s_hi = max(s_hi, x)
        s_lo = min(s_lo, x)
        rem -= 1
        if rem == 0:
            rem = every
            sk = s1 + k
            if sk >= bl:
                sk -= bl
            o_sht[o, j] = x
            o_shw[o, j, 0] = ru[sk]
            o_shw[o, j, 1] = rv[sk]
            o_energy[o, 2] += _shaft_energy(j, sk, h, wav, sf, si)
            s_lo, s_hi = _emit_envelope(o_env, st, o, j, s_lo, s_hi)
            o += 1
    st[j, ST_SUM] = s_sum
    st[j, ST_SQ] = s_sq
    st[j, ST_LO] = s_lo
    st[j, ST_HI] = s_hi
    slot += nk
    if slot >= bl:
        slot -= bl
    return slot


@njit(cache=True, inline="always", error_model="numpy")
def _next_output(rem0, o0, nk, every):
    """(steps to the next output sample, its index) nk steps on (no division)."""
    rem0 -= nk
    while rem0 <= 0:
        rem0 += every
        o0 += 1
    return rem0, o0


@njit(cache=True, error_model="numpy", _nrt=False, nogil=True)
def advance(target_step, dt, every, block, istate, state, out, model, prog):
    """Advance the state from step istate[I_STEP] to `target_step`. Returns a status code.

    state: (bs, wav, es, eslot, escr, gc, st, acc, scr, resid, jac, tqs, linv, winb, zwb,
    etb, wb) -- scr (nb, 6), resid (max_cluster,), jac (max_cluster, max_cluster), tqs
    (nt, 2), winb (shaft ends, block), zwb, etb (nb, block), wb (nb + 1, block) are
    scratch (wb's last row must stay zero); eslot is recomputed here. out: (o_body, o_sht,
    o_shw, o_elf, o_elct, o_env, o_energy). model: Assembly.packed(). block: steps per
    round (assembly.skew). prog (clusters + shafts, 4): scratch for the schedule.

    The schedule: a front advances by `block` steps per round on a grid fixed in absolute
    steps; in each round cluster c (in the order cl[:, C_ORDER]) reads its ends' waves,
    advances up to front - lag_c and writes its ends' departing waves; then every shaft
    whose two ends have both moved on does its statistics. Every output sample therefore
    receives its cluster and shaft contributions in the same order however the run is cut
    into calls (a chunked run is bit for bit the same run).
    """
    (bs, wav, es, eslot, escr, gc, st, acc, scr, resid, jac, tqs, linv, winb, zwb, etb,
     wb) = state
    (bf, bi, sf, si, ef, ei, lel, tf, ti, tab, harm, btq, cl, cb_idx, ce_idx, eni, enf) = model
    ns = sf.shape[0]
    ncl = cl.shape[0]
    h = dt
    n = istate[I_STEP]
    evals = istate[I_EVALS]
    for p in range(eni.shape[0]):  # ring slot of step n (the only modulo: once per call)
        eslot[p] = n % eni[p, EN_LEN]
    for i in range(bs.shape[0]):
        if bi[i, B_FIXED] == 1:
            scr[i, W_NEW] = 0.0
            scr[i, W_OLD] = 0.0
    nb = bs.shape[0]
    any_eta = False
    for p in range(eni.shape[0]):
        if enf[p, EN_EZ] != 0.0:
            any_eta = True
    rem0 = every - n % every  # steps to the next output sample
    o0 = (n + rem0) // every  # its index
    for c in range(ncl):  # (step reached, steps to the next output, its index)
        prog[c, 0] = n
        prog[c, 1] = rem0
        prog[c, 2] = o0
    for j in range(ns):  # the same, and the rings' slot of the step reached
        prog[ncl + j, 0] = n
        prog[ncl + j, 1] = rem0
        prog[ncl + j, 2] = o0
        prog[ncl + j, 3] = n % si[j, SH_LEN]
    front = (n // block) * block
    while True:
        front += block
        done = True
        for r in range(ncl):
            c = cl[r, C_ORDER]
            nc = prog[c, 0]
            goal = min(target_step, front - cl[c, C_LAG])
            if goal > nc:
                nk = goal - nc
                r0 = prog[c, 1]
                oc = prog[c, 2]
                _block_arrivals(cl[c, C_N0], cl[c, C_N1], nk, wav, es, eslot, eni, enf, winb,
                                zwb, etb, nb, any_eta)
                status, ev, fail = _cluster_block(c, nc, nk, r0, oc, every, h, state, out,
                                                  model, ns)
                evals += ev
                if status != OK:
                    istate[I_STEP] = nc
                    istate[I_CLUSTER] = c
                    istate[I_EVALS] = evals
                    istate[I_FAIL_STEP] = fail
                    return status
                _block_departures(cl[c, C_N0], cl[c, C_N1], nk, r0, oc, every, h, wav, es,
                                  eslot, eni, winb, wb, out[2])
                prog[c, 0] = goal
                prog[c, 1], prog[c, 2] = _next_output(r0, oc, nk, every)
            if prog[c, 0] < target_step:
                done = False
        for j in range(ns):
            nj = prog[ncl + j, 0]
            goal = min(prog[si[j, SH_CL_L], 0], prog[si[j, SH_CL_R], 0])
            if goal > nj:
                nk = goal - nj
                r0 = prog[ncl + j, 1]
                oj = prog[ncl + j, 2]
                prog[ncl + j, 3] = _shaft_stats(j, prog[ncl + j, 3], nk, r0, oj, every, h, wav,
                                                st, out, sf, si)
                prog[ncl + j, 0] = goal
                prog[ncl + j, 1], prog[ncl + j, 2] = _next_output(r0, oj, nk, every)
        if done:
            break
    for s in range(st.shape[0]):
        _fold(st, s, False)
    istate[I_STEP] = target_step if target_step > n else n
    istate[I_EVALS] = evals
    return OK


@njit(cache=True, error_model="numpy")
def initialize(bs, es, escr, model, max_cluster):
    """R, external torque, acceleration and element forces at t = 0 (arriving waves set)."""
    (bf, bi, sf, si, ef, ei, lel, tf, ti, tab, harm, btq, cl, cb_idx, ce_idx, eni, enf) = model
    nb = bs.shape[0]
    scr = np.zeros((nb, 6))
    for i in range(nb):
        scr[i, W_NEW] = bs[i, S_OMEGA]
    for p in range(eni.shape[0]):
        scr[eni[p, EN_BODY], W_ZW2] += 2.0 * enf[p, EN_Z] * es[p, ES_WIN]
    resid = np.zeros(max_cluster)
    jac = np.zeros((max_cluster, max_cluster))
    for k in range(ei.shape[0]):  # every element, also those between fixed bodies
        _element_state(k, 0.0, bs, scr, escr, ef, ei)  # h = 0: the state at t = 0 itself
    tqs = np.zeros((ti.shape[0], 2))
    for c in range(cl.shape[0]):
        _torque_time(c, 0.0, bi, tf, ti, tab, tqs, btq, cl, cb_idx)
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


@njit(cache=True, error_model="numpy")
def initial_output(h, bs, wav, es, escr, st, acc, out, model):
    """Output sample 0 (the state at t = 0; every ring's step 0 is in slot 0)."""
    (bf, bi, sf, si, ef, ei, lel, tf, ti, tab, harm, btq, cl, cb_idx, ce_idx, eni, enf) = model
    o_body, o_sht, o_shw, o_elf, o_elct, o_env, o_energy = out
    ns = sf.shape[0]
    for c in range(cl.shape[0]):
        _cluster_output(c, 0, bs, escr, st, acc, out, bf, lel, cl, cb_idx, ce_idx, ns)
    for j in range(ns):
        torque, e = _shaft_sample(j, 0, h, wav, sf, si)
        o_sht[0, j] = torque
        o_shw[0, j, 0] = wav[si[j, SH_UOFF]]
        o_shw[0, j, 1] = wav[si[j, SH_VOFF]]
        o_energy[0, 2] += e
