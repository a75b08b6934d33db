"""Compiled kernels: robot physics, moving agents, collision geometry, reward terms, rendering.

All N instances of a batch are stepped and rendered by one call of :func:`step_batch`, the
EnvPool idea without threads: no Python per instance in the hot loop. The single environment
is a batch of one. Array layouts are the ones of :mod:`visnav.sim.world`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from visnav.sim import world as W
from visnav.sim.geometry import (
    lateral_to_polyline,
    point_obstacle_distance,
    project_on_path,
    ray_box,
    ray_circle,
)

# Robot state columns.
R_X, R_Y, R_YAW, R_VL, R_VR, R_CMDL, R_CMDR, R_BATT, R_T, R_PROX, R_SEG, R_S = range(12)
R_SMAX, R_TICKS, R_STEPS, R_DONE, R_SPEED, R_OMEGA = range(12, 18)
ROBOT_COLS = 18

# Robot/physics parameter vector.
P_RADIUS, P_TRACK, P_VREF, P_VMAX, P_TAU, P_ACC, P_PHYS_HZ, P_DEC_HZ = range(8)
P_BATT_IDLE, P_BATT_SPEED, P_BATT_MIN, P_GOAL_R, P_PROX_DIST, P_PROX_TIME = range(8, 14)
P_YIELD_GAP, P_PED_YIELD_GAP = range(14, 16)
PHYS_COLS = 16

# Reward parameter vector.
(RW_GOAL, RW_COLLISION, RW_PATH_BONUS, RW_PATH_PENALTY, RW_PATH_TIGHT, RW_PATH_LOOSE,
 RW_SPEED_BONUS, RW_SPEED_LOW_PEN, RW_SPEED_HIGH_PEN, RW_SPEED_LO, RW_SPEED_HI, RW_PROGRESS_SCALED) = range(12)
REWARD_COLS = 12
# Reward terms written per step (their sum is the reward).
T_GOAL, T_COLLISION, T_PATH_BONUS, T_PATH_PENALTY, T_SPEED_BONUS, T_SPEED_PENALTY = range(6)
TERM_COLS = 6
TERM_NAMES = ("goal", "collision", "path_bonus", "path_penalty", "speed_bonus", "speed_penalty")

# Per-step quantities written for ``info``.
(Q_PROGRESS, Q_CTE, Q_SPEED, Q_CLEARANCE, Q_OBS_CLEARANCE, Q_SUCCESS, Q_COLLISION, Q_COLLISION_KIND,
 Q_BATTERY_OUT, Q_TIMEOUT, Q_S, Q_GOAL_DIST, Q_HEADING_ERR, Q_YAW_RATE, Q_NEW_PROGRESS) = range(15)
QUANT_COLS = 15
KIND_KERB = 8

# Conditions vector (lighting, fog); filled by visnav.sim.conditions.
(C_AMBIENT, C_SUN, C_SUN_X, C_SUN_Y, C_SUN_Z, C_FOG_BETA, C_AIR_R, C_AIR_G, C_AIR_B,
 C_TUNNEL_LIGHT, C_HEADLIGHT, C_HEAD_COS, C_HEAD_RANGE, C_WETNESS, C_EXPOSURE) = range(15)
COND_COLS = 15

def pack_vector(obj: object, columns: dict[str, int], size: int) -> np.ndarray:
    """A parameter vector for the kernels: ``vec[columns[name]] = float(obj.name)``."""
    vec = np.zeros(size)
    for name, col in columns.items():
        vec[col] = float(getattr(obj, name))
    return vec


# LLVM fast-math without the no-NaN/no-inf assumptions (misses are coded as inf).
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}

# Moving agents that wait for the robot this long sidestep it (see update_agents).
AGENT_WAIT_LIMIT = 3.0
SIDESTEP_SPEED = 0.5
VEHICLE_SIDESTEP = 1.3
PEDESTRIAN_SIDESTEP = 1.0

# State vector scales (see docs/observation.md).
GOAL_SCALE = 20.0
YAW_RATE_SCALE = 2.0
CTE_SCALE = 1.0
STATE_CLIP = 10.0


@njit(cache=True, inline="always")
def robot_tick(x, y, yaw, vl, vr, cmdl, cmdr, phys):
    """One physics tick of the differential drive: each wheel follows its command through a
    first-order lag with an acceleration limit, then the pose is integrated (midpoint rule).

    Returns:
        ``(x, y, yaw, vl, vr, v, w)``: new pose, wheel speeds, forward speed and yaw rate.
    """
    dt = 1.0 / phys[P_PHYS_HZ]
    lim = phys[P_ACC] * dt
    lag = dt / phys[P_TAU]
    vmax = phys[P_VMAX]
    vl = min(max(vl + min(max((cmdl - vl) * lag, -lim), lim), -vmax), vmax)
    vr = min(max(vr + min(max((cmdr - vr) * lag, -lim), lim), -vmax), vmax)
    v = 0.5 * (vl + vr)
    w = (vr - vl) / phys[P_TRACK]
    mid = yaw + 0.5 * w * dt
    x += v * math.cos(mid) * dt
    y += v * math.sin(mid) * dt
    yaw = (yaw + w * dt + math.pi) % (2.0 * math.pi) - math.pi
    return x, y, yaw, vl, vr, v, w


@njit(cache=True)
def kerb_clearance(roads, road_n, road_hw, px, py):
    """Distance from a point to the nearest kerb of the road network it stands on.

    For the union of roads this takes the best road (``max`` of half-width minus lateral
    offset), which is exact inside a single road and conservative at junction corners.
    """
    best = -1e9
    for r in range(road_n.shape[0]):
        n = road_n[r]
        if n < 2:
            continue
        c = road_hw[r] - lateral_to_polyline(roads[r], n, px, py)
        if c > best:
            best = c
    return best


@njit(cache=True)
def obstacle_clearance(obstacles, n_obs, px, py):
    """Minimum centre-to-surface distance to collidable obstacles and the nearest one's kind."""
    best = 1e9
    kind = -1
    for j in range(n_obs):
        o = obstacles[j]
        if o[W.OBS_COLLIDES] == 0.0 or o[W.OBS_ACTIVE] == 0.0:
            continue
        d = point_obstacle_distance(px, py, o)
        if d < best:
            best = d
            kind = int(o[W.OBS_KIND])
    return best, kind


@njit(cache=True)
def _track_point(track, n, s):
    ds = track[1, 3] - track[0, 3]
    fi = s / ds
    i = int(fi)
    if i < 0:
        i = 0
        fi = 0.0
    if i >= n - 1:
        i = n - 2
        fi = n - 1.0
    a = fi - i
    x = track[i, 0] * (1 - a) + track[i + 1, 0] * a
    y = track[i, 1] * (1 - a) + track[i + 1, 1] * a
    return x, y, track[i, 2]


@njit(cache=True)
def update_agents(obstacles, dynamics, n_obs, tracks, track_n, t, dt, rx, ry, phys):
    """Advance moving agents by ``dt``.

    Pedestrians walk back and forth along their crossing line; vehicles follow their lane with
    an optional smooth lane change (permanent, or a swerve that returns after a hold time) and
    leave at its end. An agent waits while the robot stands just ahead of it (within the
    proximity distance of its path), keeps waiting while the robot is ahead of or beside it
    (hysteresis), and nothing of it moves while it waits, so it never drives into a standing
    robot nor grazes it for long. After waiting ``AGENT_WAIT_LIMIT`` seconds it
    sidesteps away from the robot (vehicles up to a lane, pedestrians up to a metre), passes, and
    drifts back once the robot is behind it, so a robot without a reverse gear is never trapped."""
    radius = phys[P_RADIUS]
    for j in range(n_obs):
        d = dynamics[j]
        mode = d[W.DYN_MODE]
        if mode == W.MODE_STATIC:
            continue
        o = obstacles[j]
        if o[W.OBS_ACTIVE] == 0.0:
            continue
        k = int(d[W.DYN_TRACK])
        tr = tracks[k]
        n = track_n[k]
        length = tr[n - 1, 3]
        if t >= d[W.DYN_START_T]:
            hd = o[W.OBS_YAW]
            ahead = (rx - o[W.OBS_X]) * math.cos(hd) + (ry - o[W.OBS_Y]) * math.sin(hd)
            side = -(rx - o[W.OBS_X]) * math.sin(hd) + (ry - o[W.OBS_Y]) * math.cos(hd)
            gap = phys[P_PED_YIELD_GAP] if mode == W.MODE_PEDESTRIAN else phys[P_YIELD_GAP]
            half_width = o[W.OBS_HW] + radius + phys[P_PROX_DIST] + 0.05
            reach = o[W.OBS_HL] + radius + gap
            if d[W.DYN_WAIT] > 0.0:
                # hysteresis: a waiting agent stays put while the robot is ahead of or beside it
                blocked = -(o[W.OBS_HL] + radius) < ahead < reach + 0.3 and abs(side) < half_width + 0.6
            else:
                blocked = 0.0 < ahead < reach and abs(side) < half_width
            if blocked:
                d[W.DYN_WAIT] += dt
                if d[W.DYN_WAIT] > AGENT_WAIT_LIMIT:
                    # sidestep away from the robot (sign in the track frame)
                    away = -1.0 if side > 0.0 else 1.0
                    if d[W.DYN_DIR] < 0.0:
                        away = -away
                    limit = PEDESTRIAN_SIDESTEP if mode == W.MODE_PEDESTRIAN else VEHICLE_SIDESTEP
                    d[W.DYN_BYPASS] = min(max(d[W.DYN_BYPASS] + away * SIDESTEP_SPEED * dt, -limit), limit)
            else:
                d[W.DYN_WAIT] = 0.0
                d[W.DYN_S] += d[W.DYN_DIR] * d[W.DYN_SPEED] * dt
                if d[W.DYN_BYPASS] == 0.0:
                    # the lane-change schedule pauses while sidestepping (no pull back to the robot)
                    d[W.DYN_CLOCK] += dt
                if d[W.DYN_BYPASS] != 0.0 and ahead < -(o[W.OBS_HL] + radius + 1.0):
                    back = min(abs(d[W.DYN_BYPASS]), SIDESTEP_SPEED * dt)
                    d[W.DYN_BYPASS] -= back if d[W.DYN_BYPASS] > 0.0 else -back
        if mode == W.MODE_PEDESTRIAN:
            if d[W.DYN_S] >= length:
                d[W.DYN_S] = length
                d[W.DYN_DIR] = -1.0
            elif d[W.DYN_S] <= 0.0:
                d[W.DYN_S] = 0.0
                d[W.DYN_DIR] = 1.0
        elif d[W.DYN_S] >= length:
            o[W.OBS_ACTIVE] = 0.0
            continue
        lat = d[W.DYN_LAT_FROM]
        dur = d[W.DYN_CHANGE_DUR]
        if dur > 0.0:
            clock = d[W.DYN_CLOCK]
            a = min(max((clock - d[W.DYN_CHANGE_T0]) / dur, 0.0), 1.0)
            hold = d[W.DYN_HOLD]
            if hold >= 0.0:
                # a swerve: back to the original lane after the hold time
                a -= min(max((clock - d[W.DYN_CHANGE_T0] - dur - hold) / dur, 0.0), 1.0)
            a = a * a * (3.0 - 2.0 * a)
            lat = d[W.DYN_LAT_FROM] + (d[W.DYN_LAT_TO] - d[W.DYN_LAT_FROM]) * a
        lat += d[W.DYN_BYPASS]
        d[W.DYN_LAT] = lat
        x, y, h = _track_point(tr, n, d[W.DYN_S])
        o[W.OBS_X] = x - math.sin(h) * lat
        o[W.OBS_Y] = y + math.cos(h) * lat
        o[W.OBS_YAW] = h if d[W.DYN_DIR] >= 0.0 else h + math.pi


@njit(cache=True)
def _hash01(ix, iy):
    h = (ix * 374761393 + iy * 668265263) & 0xFFFFFFFF
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
    return ((h ^ (h >> 16)) & 0xFF) / 255.0


@njit(cache=True)
def _raster_at(raster, meta, x, y):
    cx = int(math.floor((x - meta[W.RMETA_X0]) / meta[W.RMETA_CELL]))
    cy = int(math.floor((y - meta[W.RMETA_Y0]) / meta[W.RMETA_CELL]))
    w = int(meta[W.RMETA_W])
    h = int(meta[W.RMETA_H])
    if cx < 0 or cy < 0 or cx >= w or cy >= h:
        return 0
    return raster[cy * w + cx]


@njit(cache=True)
def _obstacle_albedo(kind, zf, u, face_len, base_r, base_g, base_b):
    """Surface colour of an obstacle at height fraction ``zf`` and face coordinate ``u``."""
    r, g, b = base_r, base_g, base_b
    if kind == W.KIND_CONE:
        if 0.45 < zf < 0.7:
            r, g, b = 0.95, 0.95, 0.95
    elif kind == W.KIND_PEDESTRIAN:
        if zf > 0.86:
            r, g, b = 0.85, 0.68, 0.55
        elif zf < 0.47:
            r, g, b = 0.16, 0.17, 0.32
    elif kind == W.KIND_VEHICLE or kind == W.KIND_PARKED:
        if zf < 0.18:
            r, g, b = 0.05, 0.05, 0.05
        elif 0.58 < zf < 0.9 and 0.12 < u < face_len - 0.12:
            r, g, b = 0.18, 0.24, 0.3
    elif kind == W.KIND_BARRIER:
        if int(math.floor(u / 0.3)) % 2 == 0 and zf > 0.4:
            r, g, b = 0.95, 0.95, 0.95
    elif kind == W.KIND_BOX:
        if abs(u - 0.5 * face_len) < 0.05 or zf > 0.92:
            r, g, b = base_r * 1.25, base_g * 1.2, base_b * 1.1
    elif kind == W.KIND_WALL or kind == W.KIND_TUNNEL:
        if (zf * 8.0) % 1.0 < 0.07:
            r, g, b = base_r * 0.7, base_g * 0.7, base_b * 0.7
    return r, g, b


@njit(cache=True, fastmath=_FAST)
def render_view(
    cam_x, cam_y, cam_yaw, cam_h, f, depth_range, draw_far,
    col_u, row_v, floor_dperp, norm, floor_depth_u8, floor_fog, floor_head,
    sky_rgb, raster, meta, has_roof, ceiling_h, palette, obstacles, n_obs, cond,
    out_rgb, out_depth, zbuf,
):
    """Ray + floor casting of one first-person RGB-D frame into ``out_rgb`` (3,H,W) and
    ``out_depth`` (1,H,W). Depth is the Euclidean camera-to-point distance."""
    H = out_rgb.shape[1]
    Wd = out_rgb.shape[2]
    cy_ = math.cos(cam_yaw)
    sy_ = math.sin(cam_yaw)
    # right-hand direction of the image u axis
    rx = sy_
    ry = -cy_
    ambient = cond[C_AMBIENT]
    sun = cond[C_SUN]
    ground_light = ambient + sun * cond[C_SUN_Z]
    tunnel_light = cond[C_TUNNEL_LIGHT]
    air_r = cond[C_AIR_R]
    air_g = cond[C_AIR_G]
    air_b = cond[C_AIR_B]
    beta = cond[C_FOG_BETA]
    headlight = cond[C_HEADLIGHT]
    wet = cond[C_WETNESS]
    exposure = cond[C_EXPOSURE]
    x0 = meta[W.RMETA_X0]
    y0 = meta[W.RMETA_Y0]
    inv_cell = 1.0 / meta[W.RMETA_CELL]
    rw = int(meta[W.RMETA_W])
    rh = int(meta[W.RMETA_H])
    # --- floor (and ceiling/sky) ---
    col_dx = np.empty(Wd)
    col_dy = np.empty(Wd)
    for c in range(Wd):
        col_dx[c] = cy_ + col_u[c] * rx
        col_dy[c] = sy_ + col_u[c] * ry
    bx = cam_x - x0
    by = cam_y - y0
    for r in range(H):
        if row_v[r] > 1e-9:
            dp = floor_dperp[r]
            mirror = H - 1 - r
            for c in range(Wd):
                fx = (bx + dp * col_dx[c]) * inv_cell
                fy = (by + dp * col_dy[c]) * inv_cell
                ix = int(fx) if fx >= 0.0 else -1
                iy = int(fy) if fy >= 0.0 else -1
                m = 0
                if ix >= 0 and iy >= 0 and ix < rw and iy < rh:
                    m = raster[iy * rw + ix]
                mat = m & W.MAT_MASK
                tex = 0.92 + 0.16 * _hash01(ix, iy)
                light = tunnel_light if (m & W.ROOF_BIT) else ground_light
                if headlight > 0.0:
                    light += headlight * floor_head[r, c]
                cr = palette[mat, 0] * tex
                cg = palette[mat, 1] * tex
                cb = palette[mat, 2] * tex
                if wet > 0.0 and (mat == W.MAT_ASPHALT or mat == W.MAT_SIDEWALK):
                    # wet surfaces darken and mirror some of the sky
                    k = 0.55 * wet
                    cr = cr * (1 - k) + k * 0.5 * sky_rgb[mirror, 0]
                    cg = cg * (1 - k) + k * 0.5 * sky_rgb[mirror, 1]
                    cb = cb * (1 - k) + k * 0.5 * sky_rgb[mirror, 2]
                g = light * exposure
                if beta > 0.0:
                    t = floor_fog[r, c]
                    g *= t
                    cr = cr * g + air_r * (1 - t)
                    cg = cg * g + air_g * (1 - t)
                    cb = cb * g + air_b * (1 - t)
                else:
                    cr *= g
                    cg *= g
                    cb *= g
                zbuf[r, c] = dp
                out_depth[0, r, c] = floor_depth_u8[r, c]
                out_rgb[0, r, c] = min(255, int(cr * 255.0 + 0.5))
                out_rgb[1, r, c] = min(255, int(cg * 255.0 + 0.5))
                out_rgb[2, r, c] = min(255, int(cb * 255.0 + 0.5))
        else:
            sr = min(255, int(sky_rgb[r, 0] * 255.0 + 0.5))
            sg = min(255, int(sky_rgb[r, 1] * 255.0 + 0.5))
            sb = min(255, int(sky_rgb[r, 2] * 255.0 + 0.5))
            for c in range(Wd):
                zbuf[r, c] = 1e9
                out_depth[0, r, c] = 255
                out_rgb[0, r, c] = sr
                out_rgb[1, r, c] = sg
                out_rgb[2, r, c] = sb
            if has_roof:
                # ceiling casting: where the ceiling plane is hit under a tunnel roof
                dpc = (ceiling_h - cam_h) / max(-row_v[r], 1e-6)
                if dpc < draw_far:
                    for c in range(Wd):
                        px = cam_x + dpc * col_dx[c]
                        py = cam_y + dpc * col_dy[c]
                        m = _raster_at(raster, meta, px, py)
                        if m & W.ROOF_BIT:
                            ell = dpc * norm[r, c]
                            t = math.exp(-beta * ell)
                            lt = tunnel_light + headlight * floor_head[H - 1 - r, c]
                            tex = 0.94 + 0.12 * _hash01(int(px * 2.0), int(py * 2.0))
                            g = tex * lt * exposure * t
                            zbuf[r, c] = dpc
                            out_depth[0, r, c] = min(255, int(255.0 * min(ell, depth_range) / depth_range + 0.5))
                            out_rgb[0, r, c] = min(255, int((0.55 * g + air_r * (1 - t)) * 255.0 + 0.5))
                            out_rgb[1, r, c] = min(255, int((0.55 * g + air_g * (1 - t)) * 255.0 + 0.5))
                            out_rgb[2, r, c] = min(255, int((0.58 * g + air_b * (1 - t)) * 255.0 + 0.5))
    # --- vertical obstacles, obstacle-major with a z-buffer ---
    half_fov = math.atan(max(abs(col_u[0]), abs(col_u[Wd - 1])))
    for j in range(n_obs):
        o = obstacles[j]
        if o[W.OBS_ACTIVE] == 0.0:
            continue
        ox = o[W.OBS_X] - cam_x
        oy = o[W.OBS_Y] - cam_y
        zc = ox * cy_ + oy * sy_
        xc = ox * rx + oy * ry
        shape = int(o[W.OBS_SHAPE])
        rad = o[W.OBS_HL] if shape == 0 else math.sqrt(o[W.OBS_HL] ** 2 + o[W.OBS_HW] ** 2)
        dist = math.sqrt(zc * zc + xc * xc)
        if zc + rad < 0.05 or dist - rad > draw_far:
            continue
        if dist <= rad + 1e-6:
            c0 = 0
            c1 = Wd - 1
        else:
            ang = math.atan2(xc, zc)
            half = math.asin(min(1.0, rad / dist))
            lo = ang - half
            hi = ang + half
            if hi < -half_fov - 0.05 or lo > half_fov + 0.05:
                continue
            lo = max(lo, -half_fov - 0.01)
            hi = min(hi, half_fov + 0.01)
            c0 = max(0, int(math.floor(math.tan(lo) * f + 0.5 * Wd - 0.5)))
            c1 = min(Wd - 1, int(math.ceil(math.tan(hi) * f + 0.5 * Wd - 0.5)))
        kind = int(o[W.OBS_KIND])
        zb = o[W.OBS_ZBASE]
        zt = zb + o[W.OBS_HEIGHT]
        m = _raster_at(raster, meta, o[W.OBS_X], o[W.OBS_Y])
        for c in range(c0, c1 + 1):
            dx = cy_ + col_u[c] * rx
            dy = sy_ + col_u[c] * ry
            if shape == 0:
                t = ray_circle(cam_x, cam_y, dx, dy, o[W.OBS_X], o[W.OBS_Y], o[W.OBS_HL])
                if t == np.inf:
                    continue
                hx = cam_x + t * dx - o[W.OBS_X]
                hy = cam_y + t * dy - o[W.OBS_Y]
                inv = 1.0 / max(o[W.OBS_HL], 1e-9)
                nx = hx * inv
                ny = hy * inv
                u = 0.0
                face_len = 1.0
            else:
                t, axis, u = ray_box(cam_x, cam_y, dx, dy, o[W.OBS_X], o[W.OBS_Y], o[W.OBS_YAW],
                                     o[W.OBS_HL], o[W.OBS_HW])
                if t == np.inf:
                    continue
                ca = math.cos(o[W.OBS_YAW])
                sa = math.sin(o[W.OBS_YAW])
                sgn = 1.0 if axis > 0 else -1.0
                if abs(axis) == 1:
                    nx = sgn * ca
                    ny = sgn * sa
                    face_len = 2.0 * o[W.OBS_HW]
                else:
                    nx = -sgn * sa
                    ny = sgn * ca
                    face_len = 2.0 * o[W.OBS_HL]
            if t > draw_far:
                continue
            # rows covered by [zb, zt] at perpendicular depth t
            r_top = 0.5 * H - 0.5 - f * (zt - cam_h) / t
            r_bot = 0.5 * H - 0.5 - f * (zb - cam_h) / t
            ra = max(0, int(math.ceil(r_top)))
            rb = min(H - 1, int(math.floor(r_bot)))
            if ra > rb:
                continue
            # lit by the tunnel lamps when the face looks into a roofed cell, else by daylight
            if has_roof:
                m = _raster_at(raster, meta, cam_x + t * dx + 0.1 * nx, cam_y + t * dy + 0.1 * ny)
            if m & W.ROOF_BIT:
                shade = tunnel_light
            else:
                shade = ambient + sun * max(0.0, nx * cond[C_SUN_X] + ny * cond[C_SUN_Y])
            for r in range(ra, rb + 1):
                if t >= zbuf[r, c]:
                    continue
                zbuf[r, c] = t
                ell = t * norm[r, c]
                z = cam_h - row_v[r] * t
                zf = (z - zb) / max(zt - zb, 1e-6)
                ar, ag, ab = _obstacle_albedo(kind, zf, u, face_len, o[W.OBS_R], o[W.OBS_G], o[W.OBS_B])
                light = shade
                if headlight > 0.0:
                    cosang = 1.0 / norm[r, c]
                    hc = cond[C_HEAD_COS]
                    if cosang > hc:
                        rr = ell / cond[C_HEAD_RANGE]
                        light += headlight * (cosang - hc) / (1.0 - hc) / (1.0 + rr * rr)
                tf = math.exp(-beta * ell) if beta > 0.0 else 1.0
                cr = ar * light * exposure * tf + air_r * (1 - tf)
                cg = ag * light * exposure * tf + air_g * (1 - tf)
                cb = ab * light * exposure * tf + air_b * (1 - tf)
                out_rgb[0, r, c] = min(255, max(0, int(cr * 255.0 + 0.5)))
                out_rgb[1, r, c] = min(255, max(0, int(cg * 255.0 + 0.5)))
                out_rgb[2, r, c] = min(255, max(0, int(cb * 255.0 + 0.5)))
                out_depth[0, r, c] = min(255, int(255.0 * min(ell, depth_range) / depth_range + 0.5))


@njit(cache=True)
def state_vector(robot, path, path_n, goal, seg, cte, out):
    """Writes the 8-d ``state`` observation of ``robot`` (a row of ``ROBOT_COLS``) into ``out``; returns the
    heading error. ``seg`` is the robot's path segment, ``cte`` its cross-track error."""
    x = robot[R_X]
    y = robot[R_Y]
    yaw = robot[R_YAW]
    gx = goal[0] - x
    gy = goal[1] - y
    c = math.cos(yaw)
    s = math.sin(yaw)
    he = yaw - path[seg, 2]
    he = (he + math.pi) % (2.0 * math.pi) - math.pi
    vals = (
        (c * gx + s * gy) / GOAL_SCALE,
        (-s * gx + c * gy) / GOAL_SCALE,
        robot[R_SPEED] / 2.0,
        robot[R_OMEGA] / YAW_RATE_SCALE,
        math.sin(he),
        math.cos(he),
        cte / CTE_SCALE,
        2.0 * robot[R_BATT] - 1.0,
    )
    for k in range(8):
        out[k] = min(STATE_CLIP, max(-STATE_CLIP, vals[k]))
    return he


@njit(cache=True)
def _measure(i, robot, wb_path, wb_path_n, wb_goal, wb_roads, wb_road_n, wb_road_hw, wb_obs, wb_obs_n):
    """Project the robot on its path and measure clearances; updates the segment hint."""
    r = robot[i]
    seg, s, cte = project_on_path(wb_path[i], wb_path_n[i], r[R_X], r[R_Y], int(r[R_SEG]), 30)
    r[R_SEG] = seg
    r[R_S] = s
    kerb = kerb_clearance(wb_roads[i], wb_road_n[i], wb_road_hw[i], r[R_X], r[R_Y])
    obs_c, kind = obstacle_clearance(wb_obs[i], wb_obs_n[i], r[R_X], r[R_Y])
    return cte, kerb, obs_c, kind


@njit(cache=True)
def step_batch(
    active, wheel_cmd, robot, phys, reward_params, max_steps,
    wb_path, wb_path_n, wb_goal, wb_roads, wb_road_n, wb_road_hw,
    wb_obs, wb_obs_n, wb_dyn, wb_tracks, wb_track_n, wb_raster, wb_meta, has_roof, ceiling_h,
    cam, col_u, row_v, floor_dperp, norm, floor_depth_u8, floor_fog, floor_head, sky_rgb,
    palette, cond, distort_idx, scratch_rgb, scratch_depth,
    out_rgb, out_depth, out_state, out_quant, out_terms, zbuf,
):
    """Advance every active instance by one decision step (``phys_hz / dec_hz`` physics ticks),
    compute reward terms, the state vector and render the camera frame.

    ``active[i] == 0`` leaves instance ``i`` untouched (used by reset to render only).
    ``wheel_cmd[i]`` holds the commanded (left, right) wheel speeds for this decision.
    """
    n = robot.shape[0]
    phys_dt = 1.0 / phys[P_PHYS_HZ]
    dec_dt = 1.0 / phys[P_DEC_HZ]
    ticks_per_dec = phys[P_PHYS_HZ] / phys[P_DEC_HZ]
    radius = phys[P_RADIUS]
    for i in range(n):
        if active[i] == 0:
            continue
        r = robot[i]
        q = out_quant[i]
        terms = out_terms[i]
        for k in range(TERM_COLS):
            terms[k] = 0.0
        stepping = active[i] == 1
        step_time = dec_dt
        success = False
        collision = False
        collision_kind = -1
        battery_out = False
        if stepping:
            r[R_CMDL] = wheel_cmd[i, 0]
            r[R_CMDR] = wheel_cmd[i, 1]
            steps = r[R_STEPS] + 1.0
            target_ticks = int(math.floor(steps * ticks_per_dec + 1e-9))
            n_sub = target_ticks - int(r[R_TICKS])
            ticks_done = 0
            for _ in range(n_sub):
                ticks_done += 1
                r[R_X], r[R_Y], r[R_YAW], r[R_VL], r[R_VR], v, w = robot_tick(
                    r[R_X], r[R_Y], r[R_YAW], r[R_VL], r[R_VR], r[R_CMDL], r[R_CMDR], phys)
                r[R_SPEED] = v
                r[R_OMEGA] = w
                r[R_BATT] -= (phys[P_BATT_IDLE] + phys[P_BATT_SPEED] * abs(v)) * phys_dt
                r[R_T] += phys_dt
                r[R_TICKS] += 1.0
                update_agents(wb_obs[i], wb_dyn[i], wb_obs_n[i], wb_tracks[i], wb_track_n[i], r[R_T], phys_dt,
                              r[R_X], r[R_Y], phys)
                cte, kerb, obs_c, kind = _measure(i, robot, wb_path, wb_path_n, wb_goal, wb_roads, wb_road_n,
                                                  wb_road_hw, wb_obs, wb_obs_n)
                if obs_c <= phys[P_PROX_DIST]:
                    r[R_PROX] += phys_dt
                else:
                    r[R_PROX] = 0.0
                if obs_c <= radius or r[R_PROX] >= phys[P_PROX_TIME] - 1e-9:
                    collision = True
                    collision_kind = kind
                elif kerb <= radius:
                    collision = True
                    collision_kind = KIND_KERB
                gd = math.hypot(wb_goal[i, 0] - r[R_X], wb_goal[i, 1] - r[R_Y])
                if not collision and gd <= phys[P_GOAL_R]:
                    success = True
                if collision or success:
                    break
            r[R_STEPS] = steps
            step_time = ticks_done * phys_dt
            battery_out = (not success) and (not collision) and r[R_BATT] < phys[P_BATT_MIN]
        cte, kerb, obs_c, kind = _measure(i, robot, wb_path, wb_path_n, wb_goal, wb_roads, wb_road_n,
                                          wb_road_hw, wb_obs, wb_obs_n)
        new_progress = max(0.0, r[R_S] - r[R_SMAX])
        if stepping:
            r[R_SMAX] = max(r[R_SMAX], r[R_S])
        speed = r[R_SPEED]
        if stepping:
            # positive per-step terms are paid in proportion to new progress along the route
            # (relative to v_ref over this step's actual duration: 3 or 4 physics ticks)
            pf = 1.0
            if reward_params[RW_PROGRESS_SCALED] > 0.0:
                pf = min(1.0, new_progress / (phys[P_VREF] * step_time))
            acte = abs(cte)
            if acte <= reward_params[RW_PATH_TIGHT]:
                terms[T_PATH_BONUS] = reward_params[RW_PATH_BONUS] * pf
            elif acte > reward_params[RW_PATH_LOOSE]:
                terms[T_PATH_PENALTY] = -reward_params[RW_PATH_PENALTY]
            if reward_params[RW_SPEED_LO] <= speed <= reward_params[RW_SPEED_HI]:
                terms[T_SPEED_BONUS] = reward_params[RW_SPEED_BONUS] * pf
            elif speed < reward_params[RW_SPEED_LO]:
                terms[T_SPEED_PENALTY] = -reward_params[RW_SPEED_LOW_PEN]
            else:
                terms[T_SPEED_PENALTY] = -reward_params[RW_SPEED_HIGH_PEN]
            if success:
                terms[T_GOAL] = reward_params[RW_GOAL]
            if collision:
                terms[T_COLLISION] = -reward_params[RW_COLLISION]
        he = state_vector(r, wb_path[i], wb_path_n[i], wb_goal[i], int(r[R_SEG]), cte, out_state[i])
        q[Q_PROGRESS] = r[R_S] / max(wb_path[i, wb_path_n[i] - 1, 3], 1e-9)
        q[Q_CTE] = cte
        q[Q_SPEED] = speed
        q[Q_CLEARANCE] = min(kerb, obs_c)
        q[Q_OBS_CLEARANCE] = obs_c
        q[Q_SUCCESS] = 1.0 if success else 0.0
        q[Q_COLLISION] = 1.0 if collision else 0.0
        q[Q_COLLISION_KIND] = collision_kind
        q[Q_BATTERY_OUT] = 1.0 if battery_out else 0.0
        terminal = success or collision or battery_out
        q[Q_TIMEOUT] = 1.0 if (stepping and not terminal and r[R_STEPS] >= max_steps[i]) else 0.0
        q[Q_S] = r[R_S]
        q[Q_GOAL_DIST] = math.hypot(wb_goal[i, 0] - r[R_X], wb_goal[i, 1] - r[R_Y])
        q[Q_HEADING_ERR] = he
        q[Q_YAW_RATE] = r[R_OMEGA]
        q[Q_NEW_PROGRESS] = new_progress
        # camera frame
        cx = r[R_X]
        cyy = r[R_Y]
        if distort_idx.shape[0] == 0:
            render_view(cx, cyy, r[R_YAW], cam[0], cam[1], cam[2], cam[3], col_u, row_v, floor_dperp, norm,
                        floor_depth_u8, floor_fog[i], floor_head[i], sky_rgb[i], wb_raster[i], wb_meta[i],
                        has_roof[i], ceiling_h, palette, wb_obs[i], wb_obs_n[i], cond[i], out_rgb[i],
                        out_depth[i], zbuf)
        else:
            render_view(cx, cyy, r[R_YAW], cam[0], cam[1], cam[2], cam[3], col_u, row_v, floor_dperp, norm,
                        floor_depth_u8, floor_fog[i], floor_head[i], sky_rgb[i], wb_raster[i], wb_meta[i],
                        has_roof[i], ceiling_h, palette, wb_obs[i], wb_obs_n[i], cond[i], scratch_rgb,
                        scratch_depth, zbuf)
            H = out_rgb.shape[2]
            Wd = out_rgb.shape[3]
            for p in range(H * Wd):
                src = distort_idx[p]
                rr = p // Wd
                cc = p - rr * Wd
                if src < 0:
                    for ch in range(3):
                        out_rgb[i, ch, rr, cc] = 0
                    out_depth[i, 0, rr, cc] = 0
                else:
                    sr = src // Wd
                    sc = src - sr * Wd
                    for ch in range(3):
                        out_rgb[i, ch, rr, cc] = scratch_rgb[ch, sr, sc]
                    out_depth[i, 0, rr, cc] = scratch_depth[0, sr, sc]
