"""Compiled local planner: forward simulation of candidate action sequences.

Each candidate is a short sequence of the 6 discrete actions (one action per segment). It is
simulated with the simulator's own models, tick by tick at the physics rate: the wheel-speed
lag and acceleration limit of the robot (the same integration as
:func:`visnav.sim.kernels.step_batch`) and the moving agents' track motion including their
yielding to the robot (:func:`visnav.sim.kernels.update_agents`, run on a private copy of the
agents' state, so the prediction reacts to the candidate's own motion). Every tick checks the
collision rules with margins (contact, sustained proximity) and accumulates soft clearance
costs; the end state is scored with the global cost-to-go field and a heading term.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from visnav.planner.maps import UNREACHABLE, sample_cost, sample_grid
from visnav.sim import kernels as K
from visnav.sim import world as W
from visnav.sim.geometry import point_obstacle_distance

# Robot rollout state vector.
S_X, S_Y, S_YAW, S_VL, S_VR, S_T, S_TICKS, S_STEPS, S_PROX = range(9)
STATE_COLS = 9

# Cost parameter vector (filled from LocalPlannerConfig).
(C_CONTACT_MARGIN, C_KERB_MARGIN, C_PROX_MARGIN, C_PROX_TIME_MARGIN, C_COLLISION, C_SUCCESS,
 C_SOFT_DYN, C_W_DYN, C_SOFT_STATIC, C_W_STATIC, C_SOFT_KERB, C_W_KERB, C_W_HEADING, C_GOAL_MARGIN,
 C_KAPPA_15, C_KAPPA_30, C_PURSUIT_OFFSET, C_BLOCKING, C_TRAP) = range(19)
COST_COLS = 19

# Segment codes beyond the 6 discrete actions: follow the global path by pure pursuit (choosing
# the discrete action nearest to the pursuit curvature at every decision), on it or shifted one
# lane to the left.
PURSUIT = 6
PURSUIT_LEFT = 7


@njit(cache=True)
def _agents_clearance(agents, n, px, py):
    """Minimum centre-to-surface distance from (px, py) to the active moving agents."""
    best = 1e9
    for j in range(n):
        o = agents[j]
        if o[W.OBS_ACTIVE] == 0.0 or o[W.OBS_COLLIDES] == 0.0:
            continue
        bound = o[W.OBS_HL] if o[W.OBS_SHAPE] == 0 else o[W.OBS_HL] + o[W.OBS_HW]
        if math.hypot(px - o[W.OBS_X], py - o[W.OBS_Y]) - bound >= best:
            continue  # a lower bound of the distance already beats nothing
        d = point_obstacle_distance(px, py, o)
        if d < best:
            best = d
    return best


@njit(cache=True)
def pursuit_action(lookahead, cx0, cy0, ccell, x, y, yaw, offset, kappa15, kappa30):
    """Discrete action nearest to the pure-pursuit curvature towards the global path's
    look-ahead point (shifted ``offset`` metres to the left of the path direction)."""
    h, w, _ = lookahead.shape
    c = int((x - cx0) / ccell)
    r = int((y - cy0) / ccell)
    if r < 0 or c < 0 or r >= h or c >= w:
        return 0
    tx = lookahead[r, c, 0]
    ty = lookahead[r, c, 1]
    if not math.isfinite(tx):
        return 0
    if offset != 0.0:
        dx = tx - (cx0 + (c + 0.5) * ccell)
        dy = ty - (cy0 + (r + 0.5) * ccell)
        norm = math.hypot(dx, dy)
        if norm > 1e-6:
            tx -= dy / norm * offset
            ty += dx / norm * offset
    cs = math.cos(yaw)
    sn = math.sin(yaw)
    fwd = cs * (tx - x) + sn * (ty - y)
    left = -sn * (tx - x) + cs * (ty - y)
    d2 = fwd * fwd + left * left
    if d2 < 1e-6:
        return 0
    kappa = 2.0 * left / d2
    if fwd < 0.0:
        kappa = 1e3 if left >= 0.0 else -1e3
    mag = abs(kappa)
    if mag < 0.5 * kappa15:
        return 0
    if mag < 0.5 * (kappa15 + kappa30):
        return 1 if kappa > 0 else 2
    return 3 if kappa > 0 else 4


@njit(cache=True)
def blocked_agents(agents, n, px, py, yaw, phys, front_cos=0.5):
    """How many moving agents in front of the robot at (px, py) have it in their yield zone
    (see :func:`visnav.sim.kernels.update_agents`): they wait for the robot, and since the
    robot cannot reverse, a stop there can last for ever."""
    radius = phys[K.P_RADIUS]
    count = 0
    for j in range(n):
        o = agents[j]
        if o[W.OBS_ACTIVE] == 0.0:
            continue
        hd = o[W.OBS_YAW]
        ahead = (px - o[W.OBS_X]) * math.cos(hd) + (py - o[W.OBS_Y]) * math.sin(hd)
        side = -(px - o[W.OBS_X]) * math.sin(hd) + (py - o[W.OBS_Y]) * math.cos(hd)
        gap = phys[K.P_PED_YIELD_GAP] if o[W.OBS_KIND] == W.KIND_PEDESTRIAN else phys[K.P_YIELD_GAP]
        if not (0.0 < ahead < o[W.OBS_HL] + radius + gap and abs(side) < o[W.OBS_HW] + radius + 0.1):
            continue
        # in front of the robot (within ±acos(front_cos) of its heading; ±60° by default)
        fx = (o[W.OBS_X] - px) * math.cos(yaw) + (o[W.OBS_Y] - py) * math.sin(yaw)
        if fx > front_cos * math.hypot(o[W.OBS_X] - px, o[W.OBS_Y] - py):
            count += 1
    return count


@njit(cache=True)
def _heading_cost(ctg, cx0, cy0, ccell, x, y, yaw):
    """1 − cos of the angle between the heading and the cost-to-go descent direction."""
    hstep = ccell
    gx = sample_cost(ctg, cx0, cy0, ccell, x + hstep, y) - sample_cost(ctg, cx0, cy0, ccell, x - hstep, y)
    gy = sample_cost(ctg, cx0, cy0, ccell, x, y + hstep) - sample_cost(ctg, cx0, cy0, ccell, x, y - hstep)
    norm = math.hypot(gx, gy)
    if norm < 1e-9 or norm > 1e3:
        return 0.0
    return 1.0 - (-(gx * math.cos(yaw) + gy * math.sin(yaw)) / norm)

@njit(cache=True)
def escape_exists(x0, y0, yaw0, vl0, vr0, prox0, ticks0, steps0, phys, wheel_table, escape_codes, escape_steps,
                  kerb, static, fx0, fy0, fcell, lookahead, cx0, cy0, ccell, goal, params):
    """Whether some escape continuation from the pose ``(x0, y0, yaw0)`` with wheel speeds
    ``(vl0, vr0)`` keeps clear of kerbs and static obstacles (moving agents are ignored: they
    move on or yield). The robot cannot reverse or turn in place, so a pose facing a kerb or an
    obstacle too closely is a trap; candidates ending in one are penalised.

    Args:
        escape_codes, escape_steps: (E, S) escape continuations (actions or ``PURSUIT``) and
            their decision steps, tried in order until one is clear.

    Returns:
        True when one continuation has no predicted contact or sustained proximity (or reaches
        the goal).
    """
    phys_dt = 1.0 / phys[K.P_PHYS_HZ]
    ticks_per_dec = phys[K.P_PHYS_HZ] / phys[K.P_DEC_HZ]
    prox_dist = phys[K.P_PROX_DIST] + params[C_PROX_MARGIN]
    prox_time = phys[K.P_PROX_TIME] - params[C_PROX_TIME_MARGIN]
    contact = phys[K.P_RADIUS] + params[C_CONTACT_MARGIN]
    kerb_contact = phys[K.P_RADIUS] + params[C_KERB_MARGIN]
    goal_r = phys[K.P_GOAL_R] - params[C_GOAL_MARGIN]
    n_esc, n_seg = escape_codes.shape
    for e in range(n_esc):
        x = x0
        y = y0
        yaw = yaw0
        vl = vl0
        vr = vr0
        prox = prox0
        ticks = ticks0
        steps = steps0
        ok = True
        done = False
        for seg in range(n_seg):
            code = escape_codes[e, seg]
            for _ in range(escape_steps[e, seg]):
                a = code
                if code == PURSUIT:
                    a = pursuit_action(lookahead, cx0, cy0, ccell, x, y, yaw, 0.0, params[C_KAPPA_15],
                                       params[C_KAPPA_30])
                cmdl = wheel_table[a, 0]
                cmdr = wheel_table[a, 1]
                steps += 1.0
                n_sub = int(math.floor(steps * ticks_per_dec + 1e-9)) - int(ticks)
                for _tick in range(n_sub):
                    x, y, yaw, vl, vr, v, w = K.robot_tick(x, y, yaw, vl, vr, cmdl, cmdr, phys)
                    ticks += 1.0
                    kc = sample_grid(kerb, fx0, fy0, fcell, x, y)
                    sc = sample_grid(static, fx0, fy0, fcell, x, y)
                    if sc <= prox_dist:
                        prox += phys_dt
                    else:
                        prox = 0.0
                    if sc <= contact or kc <= kerb_contact or prox >= prox_time:
                        ok = False
                        break
                    if math.hypot(goal[0] - x, goal[1] - y) <= goal_r:
                        done = True
                        break
                if not ok or done:
                    break
            if not ok or done:
                break
        if ok:
            return True
    return False


@njit(cache=True)
def evaluate_sequences(
    state0, phys, wheel_table, sequences, segment_steps, agents0, dyn0, n_agents, tracks, track_n,
    kerb, static, fx0, fy0, fcell, ctg, cx0, cy0, ccell, lookahead, goal, params, out_cost, out_collision_time,
    out_end,
):
    """Cost of every candidate action sequence (lower is better).

    Args:
        state0: (STATE_COLS,) robot state at the decision (``S_*`` columns).
        phys: simulator physics vector (``kernels.P_*``).
        wheel_table: (6, 2) left/right wheel commands of the discrete actions.
        sequences: (C, S) action of each candidate per segment (0–5, or ``PURSUIT`` /
            ``PURSUIT_LEFT``).
        segment_steps: (C, S) decision steps per segment.
        agents0, dyn0: (M, ·) obstacle rows and motion parameters of the moving agents considered.
        n_agents: M.
        tracks, track_n: the instance's agent tracks.
        kerb, static: fine clearance grids with origin ``(fx0, fy0)`` and cell ``fcell``.
        ctg: cost-to-go grid with origin ``(cx0, cy0)`` and cell ``ccell``.
        lookahead: (h, w, 2) pure-pursuit targets on the cost grid's lattice.
        goal: (2,) goal position.
        params: (COST_COLS,) cost parameters (``C_*``).
        out_cost: (C,) written costs.
        out_collision_time: (C,) seconds into the rollout of the first predicted rule
            violation (``inf`` if none).
        out_end: (C, STATE_COLS + 1) end state of every candidate (``S_*`` columns; ``S_PROX``
            counts static proximity only) and in the last column 1.0 where the rollout ended
            early (predicted violation or goal), else 0.0. :func:`choose` checks it for traps.
    """
    n_cand, n_seg = sequences.shape
    phys_dt = 1.0 / phys[K.P_PHYS_HZ]
    ticks_per_dec = phys[K.P_PHYS_HZ] / phys[K.P_DEC_HZ]
    radius = phys[K.P_RADIUS]
    prox_dist = phys[K.P_PROX_DIST] + params[C_PROX_MARGIN]
    prox_time = phys[K.P_PROX_TIME] - params[C_PROX_TIME_MARGIN]
    contact = radius + params[C_CONTACT_MARGIN]
    kerb_contact = radius + params[C_KERB_MARGIN]
    goal_r = phys[K.P_GOAL_R] - params[C_GOAL_MARGIN]
    horizon = 0
    for s in range(n_seg):
        horizon += segment_steps[0, s]
    horizon_t = horizon / phys[K.P_DEC_HZ]
    agents = np.empty_like(agents0)
    dyn = np.empty_like(dyn0)
    for ci in range(n_cand):
        agents[:n_agents] = agents0[:n_agents]
        dyn[:n_agents] = dyn0[:n_agents]
        x = state0[S_X]
        y = state0[S_Y]
        yaw = state0[S_YAW]
        vl = state0[S_VL]
        vr = state0[S_VR]
        t = state0[S_T]
        ticks = state0[S_TICKS]
        steps = state0[S_STEPS]
        prox = state0[S_PROX]
        cost = 0.0
        ended = False
        hit_time = np.inf
        for seg in range(n_seg):
            code = sequences[ci, seg]
            for _ in range(segment_steps[ci, seg]):
                a = code
                if code == PURSUIT or code == PURSUIT_LEFT:
                    offset = params[C_PURSUIT_OFFSET] if code == PURSUIT_LEFT else 0.0
                    a = pursuit_action(lookahead, cx0, cy0, ccell, x, y, yaw, offset, params[C_KAPPA_15],
                                       params[C_KAPPA_30])
                cmdl = wheel_table[a, 0]
                cmdr = wheel_table[a, 1]
                steps += 1.0
                n_sub = int(math.floor(steps * ticks_per_dec + 1e-9)) - int(ticks)
                for _tick in range(n_sub):
                    x, y, yaw, vl, vr, v, w = K.robot_tick(x, y, yaw, vl, vr, cmdl, cmdr, phys)
                    t += phys_dt
                    ticks += 1.0
                    if n_agents > 0:
                        K.update_agents(agents, dyn, n_agents, tracks, track_n, t, phys_dt, x, y, phys)
                    elapsed = t - state0[S_T]
                    kc = sample_grid(kerb, fx0, fy0, fcell, x, y)
                    sc = sample_grid(static, fx0, fy0, fcell, x, y)
                    dc = _agents_clearance(agents, n_agents, x, y)
                    oc = min(sc, dc)
                    if oc <= prox_dist:
                        prox += phys_dt
                    else:
                        prox = 0.0
                    if oc <= contact or kc <= kerb_contact or prox >= prox_time:
                        # earlier violations are worse (later ones may still be avoided)
                        cost += params[C_COLLISION] * (2.0 - elapsed / horizon_t)
                        hit_time = elapsed
                        ended = True
                        break
                    pd = max(0.0, params[C_SOFT_DYN] - dc)
                    ps = max(0.0, params[C_SOFT_STATIC] - sc)
                    pk = max(0.0, params[C_SOFT_KERB] - kc)
                    cost += phys_dt * (params[C_W_DYN] * pd * pd + params[C_W_STATIC] * ps * ps
                                       + params[C_W_KERB] * pk * pk)
                    if math.hypot(goal[0] - x, goal[1] - y) <= goal_r:
                        cost += -params[C_SUCCESS] + elapsed
                        ended = True
                        break
                if ended:
                    break
            if ended:
                break
        if not ended:
            v_end = sample_cost(ctg, cx0, cy0, ccell, x, y)
            cost += v_end
            if v_end < UNREACHABLE:
                cost += params[C_W_HEADING] * _heading_cost(ctg, cx0, cy0, ccell, x, y, yaw)
            if abs(vl + vr) < 0.2:
                cost += params[C_BLOCKING] * blocked_agents(agents, n_agents, x, y, yaw, phys)
            sc_end = sample_grid(static, fx0, fy0, fcell, x, y)
            out_end[ci, S_PROX] = prox if sc_end <= prox_dist else 0.0
        out_end[ci, S_X] = x
        out_end[ci, S_Y] = y
        out_end[ci, S_YAW] = yaw
        out_end[ci, S_VL] = vl
        out_end[ci, S_VR] = vr
        out_end[ci, S_T] = t
        out_end[ci, S_TICKS] = ticks
        out_end[ci, S_STEPS] = steps
        out_end[ci, STATE_COLS] = 1.0 if ended else 0.0
        out_cost[ci] = cost
        out_collision_time[ci] = hit_time


@njit(cache=True)
def choose(total, end, phys, wheel_table, escape_codes, escape_steps, kerb, static, fx0, fy0, fcell, lookahead,
           cx0, cy0, ccell, goal, params, out_trapped):
    """Index of the best candidate after the recoverability check.

    Candidates are visited in ascending order of ``total``; one that ran to the end of the
    horizon is checked with :func:`escape_exists` and, when its end pose is a trap, gets
    ``params[C_TRAP]`` added to ``total``. The check only ever adds cost, so the first candidate
    that is not trapped (or whose raised cost is still the lowest) is the best, and most
    decisions check one or two end states instead of all.

    Args:
        total: (C,) candidate costs; trap costs are added in place where found.
        end: (C, STATE_COLS + 1) end states from :func:`evaluate_sequences`.
        out_trapped: (C,) written: 1.0 trapped, 0.0 free, −1.0 not checked.

    Returns:
        The index of the candidate with the lowest cost.
    """
    n = total.shape[0]
    out_trapped[:] = -1.0
    order = np.argsort(total)
    best = order[0]
    best_cost = np.inf
    for k in range(n):
        ci = order[k]
        if total[ci] >= best_cost:
            break
        if end[ci, STATE_COLS] == 0.0:
            free = escape_exists(end[ci, S_X], end[ci, S_Y], end[ci, S_YAW], end[ci, S_VL], end[ci, S_VR],
                                 end[ci, S_PROX], end[ci, S_TICKS], end[ci, S_STEPS], phys, wheel_table, escape_codes,
                                 escape_steps, kerb, static, fx0, fy0, fcell, lookahead, cx0, cy0, ccell, goal,
                                 params)
            out_trapped[ci] = 0.0 if free else 1.0
            if not free:
                total[ci] += params[C_TRAP]
        if total[ci] < best_cost:
            best_cost = total[ci]
            best = ci
    return best
