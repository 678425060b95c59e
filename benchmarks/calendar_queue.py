"""Paul's calendar queue (J. Comput. Phys. 221, 615 (2007)) over per-disk keys, and core.advance on it.

``cq_update(i, key)`` and ``cq_min()`` keep the tournament tree's semantics: the smallest key, ties
to the smallest disk index.  ``cal_advance`` is core.advance with the tree replaced by the queue
(same arithmetic, same calls); benchmarks/event_queue.py measures one against the other.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from reference_sim import core
from reference_sim.core import (A_DISSIPATED, A_TIME, A_WD_T0, C_COLLISIONS, C_CROSSINGS, C_EVENTS,
                                C_FLIGHTS, C_RNG, C_STALE, C_TC, C_WD_STREAK, DONE, FLUSH_FLIGHTS,
                                MAX_EVENTS, NEED_RANDOM, I_NX, I_NY, I_WD_EVENTS, P_FLIGHTS_FROM,
                                P_RESTITUTION, P_STRESS_BIN, P_TC, P_TOL, P_WD_WINDOW, RANDOMS_PER_EVENT,
                                add_stress, cell_insert, cell_remove, check_overlaps, end_flight, predict,
                                predict_crossing, scan_cells)

jit = numba.njit(cache=True, _nrt=False)

# ----- the queue's arrays ----------------------------------------------------------------------
# ck[i]: disk i's key; rec[4i .. 4i + 3]: disk i's record, in one cache line: where it is (its bucket
# >= 0, IN_HEAP or IN_OVERFLOW), the next and previous disk of its list (the buckets and the overflow
# are doubly linked lists) and its place in the heap; heap[:hs]: the current bucket's binary heap on
# (key, disk); bhead[b]: bucket b's first disk.
# qi (int64): Q_NB buckets (a power of 2), Q_CUR the current bucket's absolute index, Q_BASE the window's
# first, Q_HS the heap's size, Q_OVF the overflow's first disk, Q_WIN disks in the window (heap and
# buckets), Q_N disks, Q_RESCANS overflow rescans, Q_JUMPS jumps over an empty window.
# qf (float64): F_T0 the time of absolute bucket 0, F_INVW 1 / the bucket width [1/time], F_OVMIN a
# lower bound of the overflow's keys (the least key put there since its last rescan).
Q_NB, Q_CUR, Q_BASE, Q_HS, Q_OVF, Q_WIN, Q_N, Q_RESCANS, Q_JUMPS = range(9)
N_QI = 9
F_T0, F_INVW, F_OVMIN = range(3)
IN_HEAP, IN_OVERFLOW = -1, -2
QUEUE_ORDER = ("ck", "rec", "heap", "bhead", "qi", "qf")


def new_queue(n: int, nb: int | None = None) -> dict:
    """Empty queue arrays for n disks and nb buckets (default: N rounded up to a power of 2)."""
    nb = 1 << max(0, (n - 1).bit_length()) if nb is None else nb
    if nb < 1 or nb & (nb - 1):
        raise ValueError(f"the number of buckets must be a power of 2, got {nb}")
    q = {"ck": np.full(n, math.inf), "rec": np.zeros(4 * n, dtype=np.int64), "heap": np.zeros(n, dtype=np.int64),
         "bhead": np.full(nb, -1, dtype=np.int64), "qi": np.zeros(N_QI, dtype=np.int64),
         "qf": np.zeros(3)}
    q["qi"][Q_NB], q["qi"][Q_N] = nb, n
    return q


def queue_args(q: dict) -> list:
    return [q[k] for k in QUEUE_ORDER]


@jit
def _less(ka, ia, kb, ib):
    return ka < kb or (ka == kb and ia < ib)


@jit
def _sift_up(pos, ck, heap, rec):
    j = heap[pos]
    kj = ck[j]
    while pos > 0:
        par = (pos - 1) >> 1
        q = heap[par]
        if _less(kj, j, ck[q], q):
            heap[pos] = q
            rec[4 * q + 3] = pos
            pos = par
        else:
            break
    heap[pos] = j
    rec[4 * j + 3] = pos


@jit
def _sift_down(pos, hs, ck, heap, rec):
    j = heap[pos]
    kj = ck[j]
    while True:
        c = 2 * pos + 1
        if c >= hs:
            break
        if c + 1 < hs and _less(ck[heap[c + 1]], heap[c + 1], ck[heap[c]], heap[c]):
            c += 1
        q = heap[c]
        if _less(ck[q], q, kj, j):
            heap[pos] = q
            rec[4 * q + 3] = pos
            pos = c
        else:
            break
    heap[pos] = j
    rec[4 * j + 3] = pos


@jit
def _target(key, qi, qf):
    """Where a key belongs: the heap (its bucket is the current one or earlier), its bucket (inside
    the window) or the overflow (beyond it, or inf)."""
    x = (key - qf[F_T0]) * qf[F_INVW]
    if not x < qi[Q_BASE] + qi[Q_NB]:  # beyond the window, inf (or nan)
        return IN_OVERFLOW
    a = int(x) if x > 0.0 else 0  # int() truncates: monotone in the key, so equal keys share a bucket
    if a <= qi[Q_CUR]:
        return IN_HEAP
    return a & (qi[Q_NB] - 1)


@jit
def _insert(i, b, ck, rec, heap, bhead, qi, qf):
    """Put disk i (key ck[i]) where _target says: b."""
    rec[4 * i] = b
    if b == IN_HEAP:
        qi[Q_WIN] += 1
        hs = qi[Q_HS]
        heap[hs] = i
        qi[Q_HS] = hs + 1
        _sift_up(hs, ck, heap, rec)
        return
    if b == IN_OVERFLOW:
        h = qi[Q_OVF]
        qi[Q_OVF] = i
        qf[F_OVMIN] = min(qf[F_OVMIN], ck[i])
    else:
        qi[Q_WIN] += 1
        h = bhead[b]
        bhead[b] = i
    rec[4 * i + 1] = h
    rec[4 * i + 2] = -1
    if h >= 0:
        rec[4 * h + 2] = i


@jit
def _unlink(i, ck, rec, heap, bhead, qi):
    w = rec[4 * i]
    if w == IN_HEAP:
        qi[Q_WIN] -= 1
        hs = qi[Q_HS] - 1
        qi[Q_HS] = hs
        pos = rec[4 * i + 3]
        if pos < hs:
            last = heap[hs]
            heap[pos] = last
            rec[4 * last + 3] = pos
            _sift_up(pos, ck, heap, rec)
            _sift_down(rec[4 * last + 3], hs, ck, heap, rec)
        return
    p = rec[4 * i + 2]
    q = rec[4 * i + 1]
    if p >= 0:
        rec[4 * p + 1] = q
    elif w == IN_OVERFLOW:
        qi[Q_OVF] = q
    else:
        bhead[w] = q
    if q >= 0:
        rec[4 * q + 2] = p
    if w != IN_OVERFLOW:
        qi[Q_WIN] -= 1


@jit
def cq_update(i, key, ck, rec, heap, bhead, qi, qf):
    """Disk i's key is now ``key``: kept in place when its list stays the same (re-sifted in the
    heap), else O(1) out of its list or O(log k) out of the heap, and into the new one."""
    b = _target(key, qi, qf)
    w = rec[4 * i]
    ck_old = ck[i]
    ck[i] = key
    if b == w:
        if b == IN_HEAP:
            if _less(key, i, ck_old, i):
                _sift_up(rec[4 * i + 3], ck, heap, rec)
            else:
                _sift_down(rec[4 * i + 3], qi[Q_HS], ck, heap, rec)
        elif b == IN_OVERFLOW:
            qf[F_OVMIN] = min(qf[F_OVMIN], key)
        return
    _unlink(i, ck, rec, heap, bhead, qi)
    _insert(i, b, ck, rec, heap, bhead, qi, qf)


@jit
def _rescan(ck, rec, heap, bhead, qi, qf):
    """The window moved: re-bucket the overflow's disks that now fall inside it."""
    qi[Q_RESCANS] += 1
    i = qi[Q_OVF]
    qi[Q_OVF] = -1
    qf[F_OVMIN] = math.inf
    while i >= 0:
        j = rec[4 * i + 1]
        _insert(i, _target(ck[i], qi, qf), ck, rec, heap, bhead, qi, qf)
        i = j


@jit
def cq_min(ck, rec, heap, bhead, qi, qf):
    """(disk, key) of the smallest key, ties to the smallest disk (the tournament tree's root)."""
    while qi[Q_HS] == 0:
        if qi[Q_WIN] == 0:
            # nothing inside the window: jump to the overflow's earliest bucket (F_OVMIN: a lower bound of its keys)
            if not qf[F_OVMIN] < math.inf:
                return 0, ck[0]  # every key is inf: the tree's root is disk 0
            x = (qf[F_OVMIN] - qf[F_T0]) * qf[F_INVW]
            qi[Q_JUMPS] += 1
            a = max(int(x) if x > 0.0 else 0, qi[Q_CUR] + 1)
            qi[Q_CUR] = a
            qi[Q_BASE] = a
            _rescan(ck, rec, heap, bhead, qi, qf)
            continue
        cur = qi[Q_CUR] + 1
        qi[Q_CUR] = cur
        if cur >= qi[Q_BASE] + qi[Q_NB]:  # the window's end: a new window, the overflow re-bucketed
            qi[Q_BASE] = cur
            _rescan(ck, rec, heap, bhead, qi, qf)
            continue
        b = cur & (qi[Q_NB] - 1)
        i = bhead[b]
        bhead[b] = -1
        hs = qi[Q_HS]
        while i >= 0:
            heap[hs] = i
            rec[4 * i] = IN_HEAP
            _sift_up(hs, ck, heap, rec)
            hs += 1
            qi[Q_HS] = hs
            i = rec[4 * i + 1]
    j = heap[0]
    return j, ck[j]


@jit
def cq_build(keys, t0, width, ck, rec, heap, bhead, qi, qf):
    """Fill the queue with disk i's key keys[i], bucket 0 starting at t0, buckets ``width`` wide."""
    for b in range(len(bhead)):
        bhead[b] = -1
    qi[Q_CUR] = 0
    qi[Q_BASE] = 0
    qi[Q_HS] = 0
    qi[Q_WIN] = 0
    qi[Q_OVF] = -1
    qf[F_T0] = t0
    qf[F_INVW] = 1.0 / width
    qf[F_OVMIN] = math.inf
    for i in range(qi[Q_N]):
        ck[i] = keys[i]
        _insert(i, _target(ck[i], qi, qf), ck, rec, heap, bhead, qi, qf)


@jit
def cal_advance(rx, ry, vx, vy, tloc, count, last_coll, coll_t, partner, pcount, cross_t, cross_dir,
                key, tree, cx, cy, head, nxt, prv, fl_t0, fl_x0, fl_y0, buf_x, buf_len, buf_t,
                stress, urand, acc, cnt, prm, iprm, t_stop, max_events,
                ck, rec, heap, bhead, qi, qf):
    """core.advance with the calendar queue (ck, ..., qf) in place of the tree (key and tree untouched)."""
    ny = iprm[I_NY]
    nx = iprm[I_NX]
    restitution = prm[P_RESTITUTION]
    tc = prm[P_TC]
    tol = prm[P_TOL]
    wd_window = prm[P_WD_WINDOW]
    wd_events = iprm[I_WD_EVENTS]
    debug = iprm[core.I_DEBUG] != 0
    n_urand = len(urand)
    n_buf = len(buf_x)
    done = 0
    while done < max_events:
        i, t = cq_min(ck, rec, heap, bhead, qi, qf)
        if t > t_stop:
            return DONE
        if cnt[C_RNG] + RANDOMS_PER_EVENT > n_urand:
            return NEED_RANDOM
        if cnt[C_FLIGHTS] + 2 > n_buf:
            return FLUSH_FLIGHTS
        done += 1
        cnt[C_EVENTS] += 1
        acc[A_TIME] = t
        if t - acc[A_WD_T0] < wd_window:
            cnt[C_WD_STREAK] += 1
            if cnt[C_WD_STREAK] >= wd_events:
                return core.WATCHDOG
        else:
            acc[A_WD_T0] = t
            cnt[C_WD_STREAK] = 0
        rx[i] += vx[i] * (t - tloc[i])
        ry[i] += vy[i] * (t - tloc[i])
        tloc[i] = t
        p = partner[i]
        if cross_t[i] <= coll_t[i]:
            cnt[C_CROSSINGS] += 1
            d = cross_dir[i]
            cell_remove(i, cx[i] * ny + cy[i], head, nxt, prv)
            if d == 0:
                cx[i] += 1
            elif d == 1:
                cx[i] -= 1
            elif d == 2:
                cy[i] += 1
            else:
                cy[i] -= 1
            gx = cx[i]
            gy = cy[i]
            cell_insert(i, gx * ny + gy, head, nxt, prv)
            if d == 0:
                x0, x1, y0, y1 = gx + 1, gx + 2, gy - 1, gy + 2
            elif d == 1:
                x0, x1, y0, y1 = gx - 1, gx, gy - 1, gy + 2
            elif d == 2:
                x0, x1, y0, y1 = gx - 1, gx + 2, gy + 1, gy + 2
            else:
                x0, x1, y0, y1 = gx - 1, gx + 2, gy - 1, gy
            best, who = scan_cells(i, t, max(x0, 0), min(x1, nx), max(y0, 0), min(y1, ny),
                                   coll_t[i], p, rx, ry, vx, vy, tloc, head, nxt, ny, tol)
            if who != p or best < coll_t[i]:
                coll_t[i] = best
                partner[i] = who
                if who >= 0:
                    pcount[i] = count[who]
            predict_crossing(i, t, rx, ry, vx, vy, cross_t, cross_dir, cx, cy, prm, iprm)
            cq_update(i, min(coll_t[i], cross_t[i]), ck, rec, heap, bhead, qi, qf)
            if debug:
                check_overlaps(i, t, rx, ry, vx, vy, tloc, acc, prm, iprm)
        elif p >= 0:
            if count[p] != pcount[i]:
                cnt[C_STALE] += 1
                predict(i, t, rx, ry, vx, vy, tloc, count, coll_t, partner, pcount, cross_t,
                        cross_dir, cx, cy, head, nxt, prm, iprm)
                cq_update(i, min(coll_t[i], cross_t[i]), ck, rec, heap, bhead, qi, qf)
                continue
            rx[p] += vx[p] * (t - tloc[p])
            ry[p] += vy[p] * (t - tloc[p])
            tloc[p] = t
            dx = rx[i] - rx[p]
            dy = ry[i] - ry[p]
            inv = 1.0 / math.sqrt(dx * dx + dy * dy)
            ex = dx * inv
            ey = dy * inv
            g = (vx[i] - vx[p]) * ex + (vy[i] - vy[p]) * ey
            if g < 0.0:
                r_eff = restitution
                if t - last_coll[i] < tc or t - last_coll[p] < tc:
                    r_eff = 1.0
                    cnt[C_TC] += 1
                q = 0.5 * (1.0 + r_eff) * g
                vx[i] -= q * ex
                vy[i] -= q * ey
                vx[p] += q * ex
                vy[p] += q * ey
                acc[A_DISSIPATED] += 0.25 * (1.0 - r_eff * r_eff) * g * g
                if t >= prm[P_FLIGHTS_FROM]:
                    add_stress(rx[i], rx[p], abs(q * ex), stress, prm[P_STRESS_BIN])
            last_coll[i] = t
            last_coll[p] = t
            count[i] += 1
            count[p] += 1
            cnt[C_COLLISIONS] += 1
            end_flight(i, t, rx, ry, fl_t0, fl_x0, fl_y0, buf_x, buf_len, buf_t, cnt, prm, iprm)
            end_flight(p, t, rx, ry, fl_t0, fl_x0, fl_y0, buf_x, buf_len, buf_t, cnt, prm, iprm)
            predict(i, t, rx, ry, vx, vy, tloc, count, coll_t, partner, pcount, cross_t,
                    cross_dir, cx, cy, head, nxt, prm, iprm)
            predict(p, t, rx, ry, vx, vy, tloc, count, coll_t, partner, pcount, cross_t,
                    cross_dir, cx, cy, head, nxt, prm, iprm)
            cq_update(i, min(coll_t[i], cross_t[i]), ck, rec, heap, bhead, qi, qf)
            cq_update(p, min(coll_t[p], cross_t[p]), ck, rec, heap, bhead, qi, qf)
            if debug:
                check_overlaps(i, t, rx, ry, vx, vy, tloc, acc, prm, iprm)
                check_overlaps(p, t, rx, ry, vx, vy, tloc, acc, prm, iprm)
        else:
            wall = -1 - p
            if wall == core.WALL_HEATED:
                rx[i] = 0.5
                e_before = 0.5 * (vx[i] * vx[i] + vy[i] * vy[i])
                v_in = -vx[i]
                kind = iprm[core.I_WALL_KIND]
                thermal = kind == core.WALL_THERMAL
                if kind == core.WALL_MAXWELL:
                    thermal = urand[cnt[C_RNG]] < prm[core.P_ACCOMMODATION]
                    cnt[C_RNG] += 1
                if thermal:
                    core.emit_thermal(i, vx, vy, urand, cnt, prm[core.P_TWALL])
                else:
                    vx[i] = -vx[i]
                acc[core.A_MOM_HEATED] += v_in + vx[i]
                acc[core.A_INJECTED] += 0.5 * (vx[i] * vx[i] + vy[i] * vy[i]) - e_before
                cnt[core.C_HEATED_HITS] += 1
            elif wall == core.WALL_FAR:
                rx[i] = prm[core.P_LENGTH] - 0.5
                if iprm[core.I_FAR_KIND] == core.FAR_THERMAL:
                    e_before = 0.5 * (vx[i] * vx[i] + vy[i] * vy[i])
                    v_in = vx[i]
                    core.emit_thermal(i, vx, vy, urand, cnt, prm[core.P_TFAR])
                    vx[i] = -vx[i]
                    acc[core.A_MOM_FAR] += v_in - vx[i]
                    if abs(ry[i] - 0.5 * prm[core.P_WIDTH]) < 0.25 * prm[core.P_WIDTH]:
                        acc[core.A_MOM_FAR_MID] += v_in - vx[i]
                    acc[core.A_FAR_EXCHANGED] += 0.5 * (vx[i] * vx[i] + vy[i] * vy[i]) - e_before
                else:
                    acc[core.A_MOM_FAR] += 2.0 * abs(vx[i])
                    if abs(ry[i] - 0.5 * prm[core.P_WIDTH]) < 0.25 * prm[core.P_WIDTH]:
                        acc[core.A_MOM_FAR_MID] += 2.0 * abs(vx[i])
                    vx[i] = -vx[i]
                cnt[core.C_FAR_HITS] += 1
            else:
                ry[i] = 0.5 if wall == core.WALL_BOTTOM else prm[core.P_WIDTH] - 0.5
                acc[core.A_MOM_SIDE] += 2.0 * abs(vy[i])
                if abs(rx[i] - 0.5 * prm[core.P_LENGTH]) < 0.25 * prm[core.P_LENGTH]:
                    acc[core.A_MOM_SIDE_MID] += 2.0 * abs(vy[i])
                vy[i] = -vy[i]
                cnt[core.C_SIDE_HITS] += 1
            count[i] += 1
            end_flight(i, t, rx, ry, fl_t0, fl_x0, fl_y0, buf_x, buf_len, buf_t, cnt, prm, iprm)
            predict(i, t, rx, ry, vx, vy, tloc, count, coll_t, partner, pcount, cross_t,
                    cross_dir, cx, cy, head, nxt, prm, iprm)
            cq_update(i, min(coll_t[i], cross_t[i]), ck, rec, heap, bhead, qi, qf)
            if debug:
                check_overlaps(i, t, rx, ry, vx, vy, tloc, acc, prm, iprm)
    return MAX_EVENTS
