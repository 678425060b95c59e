"""Event-driven kernels for inelastic hard disks, in plain Python compiled by numba.

Everything here is ``numba.njit`` code that also runs, unchanged, in the
interpreter with ``NUMBA_DISABLE_JIT=1`` (the driver then passes Python lists
instead of numpy arrays, which the interpreter indexes about 4x faster (measured);
the arithmetic is the same IEEE double arithmetic either way).

Algorithm (see docs/reference_engine.md)
----------------------------------------
* Lazy positions: disk i stores its position at its own clock ``tloc[i]``;
  its position at time t is ``r + v (t - tloc)``.  Only disks taking part in
  an event are moved.
* Cell list: a grid of ``nx x ny`` cells, each at least one diameter wide, as
  doubly linked lists.  A disk can only touch disks of the 3 x 3 cells around
  its own.  Crossing a cell boundary is an event.
* One pending event per disk in two slots: the earliest collision (with a disk
  or a wall) and the next cell crossing.  A collision slot remembers the
  partner's collision counter at prediction time and is discarded lazily
  when it reaches the top with a stale counter.  After a crossing only the
  newly adjacent strip of three cells is searched.
* Storage order: disks are re-sorted now and then along the Z-order curve of their
  cells (``Simulation.resort``; the kernels see only indices, so the trajectory is the same).
* Event queue: a complete binary tournament tree over the disks, keyed by
  ``min(collision time, crossing time)``, each node holding its winner and the
  winner's key; O(log N) per update.
* Collisions: the paper's matrix, the normal relative velocity reversed and
  multiplied by r, the energy (1/4)(1 - r^2) g_n^2 counted as dissipated.
  TC model (Luding & McNamara, Granular Matter 1, 113 (1998)): a disk-disk
  collision within ``tc`` of either participant's previous disk-disk
  collision is elastic.
* Round-off guard: a pair is predicted to collide only when it approaches,
  b = dr . dv < -tol; a pair found overlapping by round-off and approaching
  collides at once; one that does not approach is left to separate.
* Watchdog: a run of ``watchdog_events`` consecutive events inside a window of
  ``watchdog_window`` simulated time stops the kernel (inelastic collapse).

Units: d = m = k_B = 1; [length], [time], [energy] as in the scene.
"""

from __future__ import annotations

import math

import numba

#: ``_nrt=False``: the kernels allocate nothing, and without numba's reference
#: counting of the array arguments (an atomic add per array per helper call) the
#: event loop runs 2.3x faster (measured: 0.61 -> 1.38 M collisions/s, N = 1000).
jit = numba.njit(cache=True, _nrt=False)

# ----- indices into the parameter and counter arrays -------------------------
# float parameters ``prm``
# (P_TFAR: the far wall's temperature when it is thermal, else 0)
P_LENGTH, P_WIDTH, P_CELL_X, P_CELL_Y, P_RESTITUTION, P_TC, P_TOL, P_TWALL, \
    P_ACCOMMODATION, P_FLIGHTS_FROM, P_WD_WINDOW, P_STRESS_BIN, P_TFAR = range(13)
N_PRM = 13
# int parameters ``iprm``
I_N, I_TREE, I_NX, I_NY, I_WALL_KIND, I_FLIGHTS, I_WD_EVENTS, I_DEBUG, I_FAR_KIND = range(9)
N_IPRM = 9
# float accumulators ``acc`` (cumulative since t = 0)
# (the _MID momenta count only hits on the middle half of a wall, away from the corners;
# A_FAR_EXCHANGED: the energy the far wall gave the disks, 0 unless it is thermal)
A_INJECTED, A_DISSIPATED, A_MOM_FAR, A_MOM_SIDE, A_MOM_HEATED, A_MAX_OVERLAP, A_WD_T0, \
    A_TIME, A_MOM_FAR_MID, A_MOM_SIDE_MID, A_FAR_EXCHANGED = range(11)
N_ACC = 11
#: the sizes of prm, iprm and acc before the far wall's slots (snapshots of SNAPSHOT_VERSION 2
#: made before them restore with those slots at their elastic values: 0)
N_PRM_V2, N_IPRM_V2, N_ACC_V2 = 12, 8, 10
# int counters ``cnt`` (cumulative since t = 0)
C_EVENTS, C_COLLISIONS, C_TC, C_HEATED_HITS, C_FAR_HITS, C_SIDE_HITS, C_FLIGHTS, C_RNG, \
    C_WD_STREAK, C_STALE, C_CROSSINGS = range(11)
N_CNT = 11

# heated-wall kinds, in the order of reference_sim.params.HEATED_WALL_KINDS (the scene's, checked by a test)
WALL_THERMAL, WALL_SPECULAR, WALL_MAXWELL = 0, 1, 2
# far-wall kinds, in the order of reference_sim.params.FAR_WALL_KINDS
FAR_ELASTIC, FAR_THERMAL = 0, 1
# wall partners in the collision slot: partner = -1 - wall
WALL_HEATED, WALL_FAR, WALL_BOTTOM, WALL_TOP = 0, 1, 2, 3
NO_PARTNER = -10

# kernel return codes
DONE, MAX_EVENTS, WATCHDOG, NEED_RANDOM, FLUSH_FLIGHTS = 0, 1, 2, 3, 4
#: uniforms a single event may consume (maxwell: choice + 3 for the emission)
RANDOMS_PER_EVENT = 4


@jit
def pair_time(x, y, ux, uy, xj, yj, uxj, uyj, tol):
    """Time [time] until disks at (x, y) and (xj, yj) touch; inf if they never do.

    Solves |dr + dv t| = d = 1 for the smaller root, written as
    (dr^2 - 1) / (-b + sqrt(b^2 - dv^2 (dr^2 - 1))) to avoid cancellation.
    Only approaching pairs (b = dr . dv < -tol) are considered; an approaching
    pair that already overlaps (round-off) returns 0.
    """
    dx = x - xj
    dy = y - yj
    dvx = ux - uxj
    dvy = uy - uyj
    b = dx * dvx + dy * dvy
    if b >= -tol:
        return math.inf
    r2 = dx * dx + dy * dy - 1.0
    if r2 <= 0.0:
        return 0.0
    v2 = dvx * dvx + dvy * dvy
    disc = b * b - v2 * r2
    if disc <= 0.0:
        return math.inf
    return r2 / (-b + math.sqrt(disc))


@jit
def tree_update(tree, key, m, i):
    """Replay the matches of leaf i (whose key ``key[m + i]`` changed) up to the root.

    Node k holds the winner ``tree[k]`` of its two children and the winner's key
    ``key[k]``, so a match reads one cache line (the two children are adjacent)
    instead of the keys of two disks anywhere in memory.
    """
    node = (m + i) >> 1
    while node >= 1:
        left = 2 * node
        if key[left] <= key[left + 1]:
            w = tree[left]
            kw = key[left]
        else:
            w = tree[left + 1]
            kw = key[left + 1]
        if w == tree[node] and w != i:
            return  # same winner with the same key: every match above is unchanged
        tree[node] = w
        key[node] = kw
        node >>= 1


@jit
def tree_build(tree, key, n, m):
    """Fill the tournament tree: leaves m..m+n-1 hold disks with keys key[m + i];
    the rest hold the sentinel n with key inf."""
    for i in range(m):
        tree[m + i] = i if i < n else n
        if i >= n:
            key[m + i] = math.inf
    for node in range(m - 1, 0, -1):
        left = 2 * node
        if key[left] <= key[left + 1]:
            tree[node] = tree[left]
            key[node] = key[left]
        else:
            tree[node] = tree[left + 1]
            key[node] = key[left + 1]


@jit
def cell_remove(i, c, head, nxt, prv):
    p = prv[i]
    q = nxt[i]
    if p >= 0:
        nxt[p] = q
    else:
        head[c] = q
    if q >= 0:
        prv[q] = p


@jit
def cell_insert(i, c, head, nxt, prv):
    h = head[c]
    nxt[i] = h
    prv[i] = -1
    if h >= 0:
        prv[h] = i
    head[c] = i


@jit
def scan_cells(i, t, gx0, gx1, gy0, gy1, best, who, rx, ry, vx, vy, tloc, head, nxt, ny, tol):
    """Earliest collision of disk i (at its clock t) with the disks of cells [gx0, gx1) x [gy0, gy1).

    Returns (time, partner), starting from (best, who).
    """
    x = rx[i]
    y = ry[i]
    ux = vx[i]
    uy = vy[i]
    for gx in range(gx0, gx1):
        for gy in range(gy0, gy1):
            j = head[gx * ny + gy]
            while j >= 0:
                if j != i:
                    dtj = t - tloc[j]
                    dt = pair_time(x, y, ux, uy, rx[j] + vx[j] * dtj, ry[j] + vy[j] * dtj,
                                   vx[j], vy[j], tol)
                    if t + dt < best:
                        best = t + dt
                        who = j
                j = nxt[j]
    return best, who


@jit
def predict(i, t, rx, ry, vx, vy, tloc, count, coll_t, partner, pcount, cross_t, cross_dir,
            cx, cy, head, nxt, prm, iprm):
    """Both event slots of disk i, whose clock must be t: next wall or disk collision, next crossing."""
    x = rx[i]
    y = ry[i]
    ux = vx[i]
    uy = vy[i]
    length = prm[P_LENGTH]
    width = prm[P_WIDTH]
    best = math.inf
    who = NO_PARTNER
    # walls: centres touch them at d/2
    # (conditional expressions rather than min/max: faster in the interpreter)
    if ux < 0.0:
        dt = (0.5 - x) / ux
        best = t + (dt if dt > 0.0 else 0.0)
        who = -1 - WALL_HEATED
    elif ux > 0.0:
        dt = (length - 0.5 - x) / ux
        best = t + (dt if dt > 0.0 else 0.0)
        who = -1 - WALL_FAR
    if uy < 0.0:
        dt = (0.5 - y) / uy
        tw = t + (dt if dt > 0.0 else 0.0)
        if tw < best:
            best = tw
            who = -1 - WALL_BOTTOM
    elif uy > 0.0:
        dt = (width - 0.5 - y) / uy
        tw = t + (dt if dt > 0.0 else 0.0)
        if tw < best:
            best = tw
            who = -1 - WALL_TOP
    nx = iprm[I_NX]
    ny = iprm[I_NY]
    gx = cx[i]
    gy = cy[i]
    best, who = scan_cells(i, t, gx - 1 if gx > 0 else 0, gx + 2 if gx + 2 < nx else nx,
                           gy - 1 if gy > 0 else 0, gy + 2 if gy + 2 < ny else ny,
                           best, who, rx, ry, vx, vy, tloc, head, nxt, ny, prm[P_TOL])
    coll_t[i] = best
    partner[i] = who
    if who >= 0:
        pcount[i] = count[who]
    predict_crossing(i, t, rx, ry, vx, vy, cross_t, cross_dir, cx, cy, prm, iprm)


@jit
def predict_crossing(i, t, rx, ry, vx, vy, cross_t, cross_dir, cx, cy, prm, iprm):
    """Next time disk i (clock t) leaves its cell, and the direction (0 +x, 1 -x, 2 +y, 3 -y)."""
    best = math.inf
    direction = -1
    ux = vx[i]
    uy = vy[i]
    if ux > 0.0 and cx[i] < iprm[I_NX] - 1:
        best = ((cx[i] + 1) * prm[P_CELL_X] - rx[i]) / ux
        direction = 0
    elif ux < 0.0 and cx[i] > 0:
        best = (cx[i] * prm[P_CELL_X] - rx[i]) / ux
        direction = 1
    if uy > 0.0 and cy[i] < iprm[I_NY] - 1:
        dt = ((cy[i] + 1) * prm[P_CELL_Y] - ry[i]) / uy
        if dt < best:
            best = dt
            direction = 2
    elif uy < 0.0 and cy[i] > 0:
        dt = (cy[i] * prm[P_CELL_Y] - ry[i]) / uy
        if dt < best:
            best = dt
            direction = 3
    cross_t[i] = t + (best if best > 0.0 else 0.0)
    cross_dir[i] = direction


@jit
def end_flight(i, t, rx, ry, fl_t0, fl_x0, fl_y0, buf_x, buf_len, buf_t, cnt, prm, iprm):
    """Close disk i's free flight at a collision (disk or wall) and open the next one."""
    if iprm[I_FLIGHTS] != 0:
        if fl_t0[i] >= 0.0 and t >= prm[P_FLIGHTS_FROM]:
            k = cnt[C_FLIGHTS]
            dx = rx[i] - fl_x0[i]
            dy = ry[i] - fl_y0[i]
            buf_x[k] = fl_x0[i]
            buf_len[k] = math.sqrt(dx * dx + dy * dy)
            buf_t[k] = t
            cnt[C_FLIGHTS] = k + 1
        fl_t0[i] = t
        fl_x0[i] = rx[i]
        fl_y0[i] = ry[i]


@jit
def add_stress(xa, xb, transfer, stress, bin_width):
    """Collisional momentum transfer J |n_x| across the planes between two centres, per bin.

    Bin k gets transfer * overlap([xa, xb], bin k) (see granlmp.analysis.measure.stress).
    """
    lo = min(xa, xb)
    hi = max(xa, xb)
    nb = len(stress)
    k = int(lo / bin_width)
    while k < nb:
        left = k * bin_width
        right = left + bin_width
        if left >= hi:
            break
        overlap = min(hi, right) - max(lo, left)
        if overlap > 0.0:
            stress[k] += transfer * overlap
        k += 1


@jit
def emit_thermal(i, vx, vy, urand, cnt, temperature):
    """Re-emit disk i from a thermal wall towards +x (the far wall then negates v_x):
    P(v_x) = (v_x/T_w) exp(-v_x^2/2T_w), v_y ~ N(0, T_w)."""
    k = cnt[C_RNG]
    # uniforms lie in (0, 1], so the logarithms are finite
    vx[i] = math.sqrt(-2.0 * temperature * math.log(urand[k]))
    vy[i] = math.sqrt(-2.0 * temperature * math.log(urand[k + 1])) * math.cos(2.0 * math.pi * urand[k + 2])
    cnt[C_RNG] = k + 3


@jit
def check_overlaps(k, t, rx, ry, vx, vy, tloc, acc, prm, iprm):
    """Debug mode: the largest overlap of disk k with any disk or wall at time t, into acc."""
    n = iprm[I_N]
    xk = rx[k] + vx[k] * (t - tloc[k])
    yk = ry[k] + vy[k] * (t - tloc[k])
    worst = acc[A_MAX_OVERLAP]
    for j in range(n):
        if j != k:
            dx = xk - (rx[j] + vx[j] * (t - tloc[j]))
            dy = yk - (ry[j] + vy[j] * (t - tloc[j]))
            d2 = dx * dx + dy * dy
            if d2 < 1.0:
                worst = max(worst, 1.0 - math.sqrt(d2))
    worst = max(worst, 0.5 - xk, xk - (prm[P_LENGTH] - 0.5), 0.5 - yk, yk - (prm[P_WIDTH] - 0.5))
    acc[A_MAX_OVERLAP] = worst


@jit
def advance(rx, ry, vx, vy, tloc, count, last_coll, coll_t, partner, pcount, cross_t, cross_dir,
            key, tree, cx, cy, head, nxt, prv, fl_t0, fl_x0, fl_y0, buf_x, buf_len, buf_t,
            stress, urand, acc, cnt, prm, iprm, t_stop, max_events):
    """Process events in time order up to ``t_stop`` [time] or ``max_events``.

    Returns a code: DONE (the next event is later than t_stop), MAX_EVENTS,
    WATCHDOG (collapse suspected), NEED_RANDOM (refill ``urand``) or
    FLUSH_FLIGHTS (empty the flight buffer).  No state changes on return, so
    the caller may stop and restart anywhere with the same trajectory.
    """
    m = iprm[I_TREE]
    ny = iprm[I_NY]
    nx = iprm[I_NX]
    restitution = prm[P_RESTITUTION]
    tc = prm[P_TC]
    tol = prm[P_TOL]
    wd_window = prm[P_WD_WINDOW]
    wd_events = iprm[I_WD_EVENTS]
    debug = iprm[I_DEBUG] != 0
    n_urand = len(urand)
    n_buf = len(buf_x)
    done = 0
    while done < max_events:
        i = tree[1]
        t = key[1]
        if t > t_stop:
            return DONE
        if cnt[C_RNG] + RANDOMS_PER_EVENT > n_urand:
            return NEED_RANDOM
        if cnt[C_FLIGHTS] + 2 > n_buf:
            return FLUSH_FLIGHTS
        done += 1
        cnt[C_EVENTS] += 1
        acc[A_TIME] = t
        # ---- watchdog: simulated time must keep advancing -------------------
        if t - acc[A_WD_T0] < wd_window:
            cnt[C_WD_STREAK] += 1
            if cnt[C_WD_STREAK] >= wd_events:
                return WATCHDOG
        else:
            acc[A_WD_T0] = t
            cnt[C_WD_STREAK] = 0
        # ---- bring disk i to time t ------------------------------------------
        rx[i] += vx[i] * (t - tloc[i])
        ry[i] += vy[i] * (t - tloc[i])
        tloc[i] = t
        p = partner[i]
        if cross_t[i] <= coll_t[i]:
            # ---- cell crossing: move to the neighbouring cell, search the new strip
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
            key[m + i] = min(coll_t[i], cross_t[i])
            tree_update(tree, key, m, i)
            if debug:
                check_overlaps(i, t, rx, ry, vx, vy, tloc, acc, prm, iprm)
        elif p >= 0:
            if count[p] != pcount[i]:
                # ---- stale: the partner moved on since the prediction
                cnt[C_STALE] += 1
                predict(i, t, rx, ry, vx, vy, tloc, count, coll_t, partner, pcount, cross_t,
                        cross_dir, cx, cy, head, nxt, prm, iprm)
                key[m + i] = min(coll_t[i], cross_t[i])
                tree_update(tree, key, m, i)
                continue
            # ---- disk-disk collision (the paper's matrix) ----------------------
            rx[p] += vx[p] * (t - tloc[p])
            ry[p] += vy[p] * (t - tloc[p])
            tloc[p] = t
            dx = rx[i] - rx[p]
            dy = ry[i] - ry[p]
            inv = 1.0 / math.sqrt(dx * dx + dy * dy)
            ex = dx * inv
            ey = dy * inv
            g = (vx[i] - vx[p]) * ex + (vy[i] - vy[p]) * ey  # normal approach velocity, < 0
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
            key[m + i] = min(coll_t[i], cross_t[i])
            tree_update(tree, key, m, i)
            key[m + p] = min(coll_t[p], cross_t[p])
            tree_update(tree, key, m, p)
            if debug:
                check_overlaps(i, t, rx, ry, vx, vy, tloc, acc, prm, iprm)
                check_overlaps(p, t, rx, ry, vx, vy, tloc, acc, prm, iprm)
        else:
            # ---- wall ----------------------------------------------------------
            wall = -1 - p
            if wall == WALL_HEATED:
                rx[i] = 0.5
                e_before = 0.5 * (vx[i] * vx[i] + vy[i] * vy[i])
                v_in = -vx[i]
                kind = iprm[I_WALL_KIND]
                thermal = kind == WALL_THERMAL
                if kind == WALL_MAXWELL:
                    thermal = urand[cnt[C_RNG]] < prm[P_ACCOMMODATION]
                    cnt[C_RNG] += 1
                if thermal:
                    emit_thermal(i, vx, vy, urand, cnt, prm[P_TWALL])
                else:
                    vx[i] = -vx[i]
                acc[A_MOM_HEATED] += v_in + vx[i]
                acc[A_INJECTED] += 0.5 * (vx[i] * vx[i] + vy[i] * vy[i]) - e_before
                cnt[C_HEATED_HITS] += 1
            elif wall == WALL_FAR:
                rx[i] = prm[P_LENGTH] - 0.5
                if iprm[I_FAR_KIND] == FAR_THERMAL:
                    # the heated wall's law mirrored: re-emitted towards -x at the far wall's temperature
                    e_before = 0.5 * (vx[i] * vx[i] + vy[i] * vy[i])
                    v_in = vx[i]
                    emit_thermal(i, vx, vy, urand, cnt, prm[P_TFAR])
                    vx[i] = -vx[i]
                    acc[A_MOM_FAR] += v_in - vx[i]
                    if abs(ry[i] - 0.5 * prm[P_WIDTH]) < 0.25 * prm[P_WIDTH]:
                        acc[A_MOM_FAR_MID] += v_in - vx[i]
                    acc[A_FAR_EXCHANGED] += 0.5 * (vx[i] * vx[i] + vy[i] * vy[i]) - e_before
                else:
                    acc[A_MOM_FAR] += 2.0 * abs(vx[i])
                    if abs(ry[i] - 0.5 * prm[P_WIDTH]) < 0.25 * prm[P_WIDTH]:
                        acc[A_MOM_FAR_MID] += 2.0 * abs(vx[i])
                    vx[i] = -vx[i]
                cnt[C_FAR_HITS] += 1
            else:
                ry[i] = 0.5 if wall == WALL_BOTTOM else prm[P_WIDTH] - 0.5
                acc[A_MOM_SIDE] += 2.0 * abs(vy[i])
                if abs(rx[i] - 0.5 * prm[P_LENGTH]) < 0.25 * prm[P_LENGTH]:
                    acc[A_MOM_SIDE_MID] += 2.0 * abs(vy[i])
                vy[i] = -vy[i]
                cnt[C_SIDE_HITS] += 1
            count[i] += 1
            end_flight(i, t, rx, ry, fl_t0, fl_x0, fl_y0, buf_x, buf_len, buf_t, cnt, prm, iprm)
            predict(i, t, rx, ry, vx, vy, tloc, count, coll_t, partner, pcount, cross_t,
                    cross_dir, cx, cy, head, nxt, prm, iprm)
            key[m + i] = min(coll_t[i], cross_t[i])
            tree_update(tree, key, m, i)
            if debug:
                check_overlaps(i, t, rx, ry, vx, vy, tloc, acc, prm, iprm)
    return MAX_EVENTS


@jit
def initialise(rx, ry, vx, vy, tloc, count, coll_t, partner, pcount, cross_t, cross_dir,
               key, tree, cx, cy, head, nxt, prv, prm, iprm, t):
    """Cells, first predictions and the tournament tree for disks whose clocks are all t."""
    n = iprm[I_N]
    m = iprm[I_TREE]
    nx = iprm[I_NX]
    ny = iprm[I_NY]
    for c in range(nx * ny):
        head[c] = -1
    for i in range(n):
        gx = min(max(int(rx[i] / prm[P_CELL_X]), 0), nx - 1)
        gy = min(max(int(ry[i] / prm[P_CELL_Y]), 0), ny - 1)
        cx[i] = gx
        cy[i] = gy
        cell_insert(i, gx * ny + gy, head, nxt, prv)
    for i in range(n):
        predict(i, t, rx, ry, vx, vy, tloc, count, coll_t, partner, pcount, cross_t, cross_dir,
                cx, cy, head, nxt, prm, iprm)
        key[m + i] = min(coll_t[i], cross_t[i])
    tree_build(tree, key, n, m)


@jit
def rebuild_order(cx, cy, head, nxt, prv, key, tree, coll_t, cross_t, n, m, ny):
    """Cell lists and tournament tree rebuilt after the disks were permuted (Simulation.resort):
    each cell's list in index order, each leaf keyed by its disk's pending events."""
    for c in range(len(head)):
        head[c] = -1
    for i in range(n - 1, -1, -1):
        cell_insert(i, cx[i] * ny + cy[i], head, nxt, prv)
    for i in range(n):
        key[m + i] = min(coll_t[i], cross_t[i])
    tree_build(tree, key, n, m)
