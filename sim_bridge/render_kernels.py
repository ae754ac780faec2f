"""Compiled kernels of the simulator's camera (the sim's only module that imports numba).

One call of :func:`render_frame` renders one frame:

1. the attitude: the sub-rows' rays rotated by the camera's pitch (a rotation in the x-z
   plane, exact), and per sub-row the cross-track angle shift ``delta`` of the roll (the
   small-angle model of ``sim_bridge/camera.py``);
2. a ray cast per sub-sample row in the x-z plane: the terrain varies along x only and the
   camera does not yaw (its roll is modelled as a cross-track shift), so every ray of a row
   meets the ground at the same x (ray directions are scaled so their x and z parts depend
   on the row only);
3. the supersampled sub-image: per row, the texture's two columns around that ground x,
   then per sub-column ``y = y0 + t * s`` and a bilinear periodic lookup, where ``s`` is the
   sub-column's ``tan_psi`` (unrolled rows) or ``rho tan(atan(tan_psi / rho) - delta)`` (rolled
   rows; ``rho`` the length of the row's scaled x-z ray); a texture that varies along x only
   needs one value per row (:func:`_grating_frame`), unless a roll lifts some rays above the
   horizon;
4. the separable acceptance filter: rows first (contiguous runs), then columns over a
   sub-image stored by column phase (sub-column ``m * s + k`` at ``k * M + m``), so each tap
   of the column pass reads a contiguous run too;
5. optionally sensor noise from a counter-based RNG (splitmix64 + Box-Muller) keyed by
   (seed, frame index, pixel), and quantisation to uint8.

At zero pitch and roll steps 1 and 3 take exactly the arithmetic of the unrotated camera, so
its frames are bit-identical to those of the renderer before it could rotate.

As in ``avdm_uav/model/kernels.py``, inner loops run over 1-D slices indexed from zero with
float32 constants and no per-element branches, so LLVM vectorises them.
"""

from __future__ import annotations

import numba as nb
import numpy as np

_FASTMATH = {"reassoc", "contract", "nsz"}

# Indices into the packed float64 parameter vector of render_frame.
P_X0 = 0  # camera x, m
P_Y0 = 1  # camera y, m
P_Z0 = 2  # camera height above the datum, m
P_HX0 = 3  # terrain: x of the first sample, m
P_INV_DX = 4  # terrain: 1 / sample spacing, 1/m
P_H_MAX = 5  # terrain: highest sample, m
P_SLOPE = 6  # terrain: max |dh/dx| of the samples
P_ORIGIN_X = 7  # texture phase offsets, m
P_ORIGIN_Y = 8
P_INV_TX = 9  # 1 / texel size along x and along y, 1/m
P_INV_TY = 10
P_SKY = 11  # intensity of rays that miss the ground
P_NOISE_STD = 12  # sensor noise, intensity units
P_TP_MIN = 13  # the lowest and highest tan_psi of the sub-columns
P_TP_MAX = 14
P_TY = 15  # texels of the tile along y (the padded texel array may be wider)
P_MOUNT_ROLL = 16  # the camera's roll on its mount (right side down positive), rad
P_PSI_MAX = 17  # the largest |cross-track angle| of the sub-columns, rad
N_PARAMS = 18

ROLL_LINE_MIN_DEN = 1e-3  # a rolled row takes the blended line only if cos(psi - delta) / cos(psi) stays above this
ROLL_MAX_S = 1e4  # rolled rays nearer the horizon than atan(1e4) (0.006 deg) are looked up there

MAX_STEPS = 4096  # ray-march iterations before a grazing ray settles for where it is


@nb.njit(cache=True, nogil=True)
def cast_ray(x0, z0, dx, dz, heights, hx0, inv_dx, h_max, max_slope):  # pragma: no cover - compiled
    """First t >= 0 with z0 - t dz = h(x0 + t dx) (dz > 0 points down), or -1 if none.

    Each step is the larger of two that cannot pass the first root: the Lipschitz step
    f / (|dz| + |dx| max_slope), and the walk to the end of the current profile segment,
    on which f is linear, so a root on it is found exactly. Beyond the profile's ends the
    terrain is level.
    """
    if abs(dz) < 1e-12:
        dz = 0.0  # level to rounding (a horizon ray): it would "hit" at 1e16 m
    n = heights.shape[0]
    x_lo = hx0
    x_hi = hx0 + (n - 1) / inv_dx
    lip = abs(dz) + abs(dx) * max_slope
    if dz > 0.0:
        t = max(0.0, (z0 - h_max) / dz)  # no hit before the ray is below the highest point
    elif z0 >= h_max:
        return -1.0  # level or rising, above all terrain: sky
    else:
        t = 0.0
    for _ in range(MAX_STEPS):
        x = x0 + t * dx
        if x < x_lo or (x == x_lo and dx <= 0.0):
            h = heights[0]
            slope = 0.0
            seg = (x_lo - x) / dx if dx > 0.0 else np.inf
        elif x > x_hi or (x == x_hi and dx >= 0.0):
            h = heights[n - 1]
            slope = 0.0
            seg = (x - x_hi) / -dx if dx < 0.0 else np.inf
        else:  # inside, on the segment [i, i + 1] the ray runs along next
            u = (x - hx0) * inv_dx
            if dx >= 0.0:
                i = min(int(u), n - 2)
            else:
                i = max(int(np.ceil(u)) - 1, 0)
            h = heights[i] + (u - i) * (heights[i + 1] - heights[i])
            slope = (heights[i + 1] - heights[i]) * inv_dx
            if dx > 0.0:
                seg = (i + 1 - u) / (inv_dx * dx)
            elif dx < 0.0:
                seg = (u - i) / (inv_dx * -dx)
            else:
                seg = np.inf
        f = z0 - t * dz - h
        if f <= 0.0:
            return t
        fp = -dz - dx * slope  # df/dt on this segment
        if fp < 0.0 and -f / fp <= seg:
            return t - f / fp
        if seg == np.inf:
            return -1.0  # level or rising ray over level terrain, above it: sky
        t += max(f / lip, seg) if lip > 0.0 else seg
    return t


@nb.njit(cache=True, nogil=True)
def cast_rows(x0, z0, dir_x, dir_z, heights, hx0, inv_dx, h_max, max_slope, t_out):  # pragma: no cover - compiled
    """t_out[q] = cast_ray for every row direction (dir_x[q], dir_z[q]); -1 where sky."""
    for q in range(dir_x.shape[0]):
        t_out[q] = cast_ray(x0, z0, dir_x[q], dir_z[q], heights, hx0, inv_dx, h_max, max_slope)


@nb.njit(cache=True, nogil=True)
def pitched_rows(pitch, dir_x, dir_z, out_x, out_z):  # pragma: no cover - compiled
    """The rows' rays rotated by ``pitch`` (rad, nose up): (dir_x, dir_z) themselves at 0.

    A nose-up pitch turns a downward ray forward: angle from the nadir ``a -> a + pitch``,
    ``(sin a, cos a) -> (sin(a + pitch), cos(a + pitch))``, exact for any scaled ray.
    """
    if pitch == 0.0:
        return dir_x, dir_z
    c = np.cos(pitch)
    s = np.sin(pitch)
    for q in range(dir_x.shape[0]):
        out_x[q] = dir_x[q] * c + dir_z[q] * s
        out_z[q] = dir_z[q] * c - dir_x[q] * s
    return out_x, out_z


@nb.njit(cache=True, nogil=True)
def _roll_rows(p, roll, cos_cam, cos_body, rho, ra, rb, rc, grating):  # pragma: no cover - compiled
    """Per sub-row roll coefficients; returns (any row rolled, any sample above the horizon).

    Row q's cross-track shift is ``delta = mount_roll cos_cam[q] + roll cos_body[q]`` (rad; the
    first-order change of a ray's angle out of the x-z plane under a roll about the camera's
    or the body's x axis is minus the roll times the cosine of the ray's angle from that
    frame's z axis). A sub-column with ``s = tan_psi`` then sees
    ``s' = (s ra - rb) / (ra + s rc)`` with ``ra = cos delta``, ``rb = rho sin delta``,
    ``rc = sin delta / rho``, and the sky where ``ra + s rc <= 0`` (``cos(psi - delta) <= 0``).
    A ``grating`` (varying along x only) does not need the coefficients unless some
    ``|delta| + P_PSI_MAX`` reaches 90 deg: then they are left unset and the sky is False.
    """
    mount = p[P_MOUNT_ROLL]
    if mount == 0.0 and roll == 0.0:
        return False, False
    if grating:
        d_max = 0.0
        for q in range(ra.shape[0]):
            d_max = max(d_max, abs(mount * cos_cam[q] + roll * cos_body[q]))
        if d_max + p[P_PSI_MAX] < 0.5 * np.pi - 1e-9:
            return True, False
    tp_lo = p[P_TP_MIN]
    tp_hi = p[P_TP_MAX]
    sky = False
    for q in range(ra.shape[0]):
        d = mount * cos_cam[q] + roll * cos_body[q]
        cd = np.cos(d)
        sd = np.sin(d)
        ra[q] = cd
        rb[q] = rho[q] * sd
        rc[q] = sd / rho[q]
        if cd + tp_lo * rc[q] <= 0.0 or cd + tp_hi * rc[q] <= 0.0:
            sky = True
    return True, sky


@nb.njit(cache=True, nogil=True)
def _texel_x(p, t, dir_x, tx):  # pragma: no cover - compiled
    """(column i, weight of column i + 1) of the texture at a row's ground x."""
    u = (p[P_X0] + t * dir_x + p[P_ORIGIN_X]) * p[P_INV_TX]
    u -= np.floor(u / tx) * tx
    i = min(int(u), tx - 1)
    return i, np.float32(u - i)


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _grating_frame(p, t_rows, dir_x, texels, s, w_rows, vals, img):  # pragma: no cover - compiled
    """A texture that varies along x only: one value per sub-row, filtered down the rows.

    Every sample of a sub-row is the same and each pixel's column weights sum to 1, so the
    column pass is the identity and each image row is one value.
    """
    tx = texels.shape[0] - 1
    sky = np.float32(p[P_SKY])
    one = np.float32(1.0)
    for q in range(t_rows.shape[0]):
        t = t_rows[q]
        if t < 0.0:
            vals[q] = sky
        else:
            i, fx = _texel_x(p, t, dir_x[q], tx)
            vals[q] = (one - fx) * texels[i, 0] + fx * texels[i + 1, 0]
    rows, cols = img.shape
    taps = w_rows.shape[1]
    for r in range(rows):
        v = np.float32(0.0)
        for j in range(taps):
            v += w_rows[r, j] * vals[r * s + j]
        out = img[r]
        for c in range(cols):
            out[c] = v


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _sample_rows(p, t_rows, dir_x, tp_rel, texels, line, sub, rolled, tp, ra, rb, rc, cols):  # pragma: no cover - compiled
    """sub[q, :] = a 2-D texture along sub-row q's ground line (columns in tp_rel's order).

    ``tp_rel`` is each sub-column's tan_psi minus the lowest, ``p[P_TP_MIN]``.
    One sub-row sees one ground x, so the texture's two columns around it are blended once
    per row into ``line`` (contiguous, vectorised) over the span of texels the row's
    samples reach, unwrapped; each sample is then a linear lookup in ``line``. Rows whose
    span exceeds ``line`` (far, grazing rows) take the direct bilinear, wrapped lookup.
    If ``rolled``, rows with a roll shift (``ra, rb, rc`` of :func:`_roll_rows`) go to
    :func:`_sample_rolled_row` with ``tp``, the sub-columns' tan_psi. ``cols``: (2, NC) float32
    scratch (a row's texel weights and indices).
    """
    tx = texels.shape[0] - 1
    ty = int(p[P_TY])
    nc = tp_rel.shape[0]
    fty = np.float32(ty)
    rty = np.float32(1.0 / ty)
    sky = np.float32(p[P_SKY])
    one = np.float32(1.0)
    zero = np.float32(0.0)
    tp_lo = p[P_TP_MIN]
    tp_hi = p[P_TP_MAX]
    w_at = cols[0]  # a row's texel weights and indices (scratch)
    j_at = cols[1].view(np.uint32)
    for q in range(sub.shape[0]):
        row = sub[q]
        t = t_rows[q]
        if t < 0.0:
            for c in range(nc):
                row[c] = sky
            continue
        i, fx = _texel_x(p, t, dir_x[q], tx)
        col0 = texels[i]
        col1 = texels[i + 1]
        if rolled and (ra[q] != 1.0 or rc[q] != 0.0):
            _sample_rolled_row(p, t, col0, col1, fx, tp, ra[q], rb[q], rc[q], line, cols, row)
            continue
        vb = (p[P_Y0] + p[P_ORIGIN_Y]) * p[P_INV_TY]  # texel coordinate of the camera's y
        st = t * p[P_INV_TY]  # texels per unit of tan_psi
        v_first = vb + st * tp_lo
        j_first = np.floor(v_first)
        span = int(np.floor(vb + st * tp_hi) - j_first) + 2
        st32 = np.float32(st)
        if span <= line.shape[0] - 8:
            js = min(int(j_first - np.floor(j_first / ty) * ty), ty - 1)  # wrapped start
            k = 0
            while k < span:
                run = min(span - k, ty - js)
                a0 = col0[js : js + run]
                a1 = col1[js : js + run]
                dst = line[k : k + run]
                for m in range(run):
                    dst[m] = a0[m] + fx * (a1[m] - a0[m])
                k += run
                js = 0
            # v >= 0 by construction (both terms are), and v < span - 1 up to rounding: an
            # unsigned index needs no wrap-around check. ``line`` has 8 spare, finite slots.
            # Two passes, as in _sample_rolled_row: the indices and weights (vectorised), then
            # the lookups; the same operations per sample as in one.
            off = np.float32(v_first - j_first)
            for c in range(nc):
                v = off + st32 * tp_rel[c]
                j = np.uint32(v)
                j_at[c] = j
                w_at[c] = v - np.float32(j)
            for c in range(nc):
                j = j_at[c]
                fy = w_at[c]
                a = line[j]
                row[c] = a + fy * (line[j + np.uint32(1)] - a)
            continue
        vb32 = np.float32(vb - np.floor(vb / ty) * ty)
        tp32 = np.float32(tp_lo)
        for c in range(nc):
            v = vb32 + st32 * (tp_rel[c] + tp32)
            v = v - np.floor(v * rty) * fty  # [0, ty] up to rounding
            j = min(max(int(v), 0), ty - 1)
            fy = min(max(v - np.float32(j), zero), one)
            a0 = col0[j]
            b0 = col0[j + 1]
            a = a0 + fx * (col1[j] - a0)
            b = b0 + fx * (col1[j + 1] - b0)
            row[c] = a + fy * (b - a)


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True, error_model="numpy")  # no zero-division checks: vectorised
def _sample_rolled_row(p, t, col0, col1, fx, tp, ra, rb, rc, line, cols, row):  # pragma: no cover - compiled
    """row[c] = the texture along one rolled sub-row's ground line (columns in tp's order).

    Sub-column c sees ``y = y0 + t s'``, ``s' = (tp[c] ra - rb) / (ra + tp[c] rc)`` (see
    :func:`_roll_rows`), increasing with tp. As in :func:`_sample_rows`: through the blended
    line when every sample sees the ground and the span fits, else the direct bilinear,
    wrapped lookup, with the sky where ``ra + tp[c] rc <= 0``. Two passes: each sample's
    texel index and weight into ``cols`` ((2, NC) float32 scratch: weights, indices as
    uint32; no lookups, so vectorised), then the lookups.
    """
    ty = int(p[P_TY])
    nc = tp.shape[0]
    fys = cols[0]
    js = cols[1].view(np.uint32)
    fty = np.float32(ty)
    rty = np.float32(1.0 / ty)
    sky = np.float32(p[P_SKY])
    one = np.float32(1.0)
    zero = np.float32(0.0)
    tp_lo = p[P_TP_MIN]
    tp_hi = p[P_TP_MAX]
    vb = (p[P_Y0] + p[P_ORIGIN_Y]) * p[P_INV_TY]  # texel coordinate of the camera's y
    st = t * p[P_INV_TY]  # texels per unit of s'
    st32 = np.float32(st)
    a32 = np.float32(ra)
    b32 = np.float32(rb)
    c32 = np.float32(rc)
    den_lo = ra + tp_lo * rc
    den_hi = ra + tp_hi * rc
    if den_lo > ROLL_LINE_MIN_DEN and den_hi > ROLL_LINE_MIN_DEN:
        s_lo = (tp_lo * ra - rb) / den_lo
        s_hi = (tp_hi * ra - rb) / den_hi
        v_first = vb + st * s_lo
        j_first = np.floor(v_first)
        span = int(np.floor(vb + st * s_hi) - j_first) + 2
        if span <= line.shape[0] - 8:
            js0 = min(int(j_first - np.floor(j_first / ty) * ty), ty - 1)  # wrapped start
            k = 0
            while k < span:
                run = min(span - k, ty - js0)
                a0 = col0[js0 : js0 + run]
                a1 = col1[js0 : js0 + run]
                dst = line[k : k + run]
                for m in range(run):
                    dst[m] = a0[m] + fx * (a1[m] - a0[m])
                k += run
                js0 = 0
            # v in [0, span - 1) up to rounding, clamped: the denominators stay above
            # ROLL_LINE_MIN_DEN, so every s' is finite. ``line`` has 8 spare, finite slots.
            off = np.float32(v_first - j_first)
            lo32 = np.float32(s_lo)
            v_max = np.float32(span - 1)
            for c in range(nc):
                s = tp[c]
                v = off + st32 * ((s * a32 - b32) / (a32 + s * c32) - lo32)
                v = v if v > zero else zero
                v = v if v < v_max else v_max
                j = np.uint32(v)
                js[c] = j
                fys[c] = v - np.float32(j)
            for c in range(nc):
                j = js[c]
                fy = fys[c]
                a = line[j]
                row[c] = a + fy * (line[j + np.uint32(1)] - a)
            return
    vb32 = np.float32(vb - np.floor(vb / ty) * ty)
    s_max = np.float32(ROLL_MAX_S)
    top = np.float32(ty - 1)
    above = np.float32(2.0)  # a weight that marks the sky
    for c in range(nc):
        s = tp[c]
        den = a32 + s * c32
        ground = den > zero
        sr = (s * a32 - b32) / (den if ground else one)
        sr = sr if sr > -s_max else -s_max
        sr = sr if sr < s_max else s_max
        v = vb32 + st32 * sr
        v = v - np.floor(v * rty) * fty  # [0, ty] up to rounding
        v = v if v > zero else zero
        vj = np.floor(v)
        vj = vj if vj < top else top
        fy = v - vj
        fy = fy if fy < one else one
        js[c] = np.uint32(vj)
        fys[c] = fy if ground else above
    for c in range(nc):
        j = js[c]
        fy = fys[c]
        ground = fy <= one
        fy = fy if ground else zero
        a0 = col0[j]
        b0 = col0[j + np.uint32(1)]
        a = a0 + fx * (col1[j] - a0)
        b = b0 + fx * (col1[j + np.uint32(1)] - b0)
        row[c] = a + fy * (b - a) if ground else sky


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _filter(sub, s, w_rows, w_cols_t, acc, img):  # pragma: no cover - compiled
    """img[r, c] = sum_jk w_rows[r, j] w_cols_t[k, c] sub[r s + j, column c s + k].

    ``sub``'s columns are stored by phase: sub-column ``m s + k`` at ``k M + m``, so tap k
    of the column pass reads the contiguous run starting at ``(k % s) M + k // s``. Taps
    go three at a time (fewer passes over ``acc`` and ``img``).
    """
    rows, cols = img.shape
    taps_r = w_rows.shape[1]
    taps_c = w_cols_t.shape[0]
    m = sub.shape[1] // s
    nc = sub.shape[1]
    zero = np.float32(0.0)
    for r in range(rows):
        base = r * s
        for c in range(nc):
            acc[c] = zero
        j = 0
        while j + 3 <= taps_r:
            w0 = w_rows[r, j]
            w1 = w_rows[r, j + 1]
            w2 = w_rows[r, j + 2]
            s0 = sub[base + j]
            s1 = sub[base + j + 1]
            s2 = sub[base + j + 2]
            for c in range(nc):
                acc[c] += w0 * s0[c] + w1 * s1[c] + w2 * s2[c]
            j += 3
        while j < taps_r:
            w0 = w_rows[r, j]
            s0 = sub[base + j]
            for c in range(nc):
                acc[c] += w0 * s0[c]
            j += 1
        out = img[r]
        for c in range(cols):
            out[c] = zero
        j = 0
        while j + 3 <= taps_c:
            b0 = (j % s) * m + j // s
            b1 = ((j + 1) % s) * m + (j + 1) // s
            b2 = ((j + 2) % s) * m + (j + 2) // s
            a0 = acc[b0 : b0 + cols]
            a1 = acc[b1 : b1 + cols]
            a2 = acc[b2 : b2 + cols]
            w0 = w_cols_t[j]
            w1 = w_cols_t[j + 1]
            w2 = w_cols_t[j + 2]
            for c in range(cols):
                out[c] += w0[c] * a0[c] + w1[c] * a1[c] + w2[c] * a2[c]
            j += 3
        while j < taps_c:
            b0 = (j % s) * m + j // s
            a0 = acc[b0 : b0 + cols]
            w0 = w_cols_t[j]
            for c in range(cols):
                out[c] += w0[c] * a0[c]
            j += 1


@nb.njit(cache=True, nogil=True)
def _splitmix64(z):  # pragma: no cover - compiled
    z = z + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@nb.njit(cache=True, nogil=True)
def frame_key(seed, frame_index):  # pragma: no cover - compiled
    """The noise stream's key for one frame: any frame can be rendered alone."""
    return _splitmix64(_splitmix64(np.uint64(seed)) ^ np.uint64(frame_index))


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True, error_model="numpy")
def gaussian_noise(key, out, work):  # pragma: no cover - compiled
    """out[p] ~ N(0, 1), a pure function of (key, p): Box-Muller on splitmix64 outputs.

    Pair k takes ``z = splitmix64(key + k)``: its top 24 bits give ``u1`` in (0, 1), its
    lowest 24 bits the angle (2 bits of quadrant, 22 within it); pixel k gets
    ``r cos a`` and pixel ``k + ceil(n / 2)`` gets ``r sin a``, ``r = sqrt(-2 ln u1)``.
    ln and sin/cos are float32 polynomials (within 2e-5 of libm's over the whole range),
    written out so the loops vectorise; ``u1 >= 2^-25`` bounds |out| by 5.9.
    ``work`` is (5, ceil(n / 2)) float32 scratch.
    """
    key = np.uint64(key)
    n = out.shape[0]
    half = (n + 1) // 2
    xs = work[0, :half]
    ca = work[1, :half]
    sa = work[2, :half]
    mant = work[3, :half].view(np.int32)
    rad = work[4, :half]
    one = np.float32(1.0)
    two = np.float32(2.0)
    hf = np.float32(0.5)
    quarter_turn = np.float32(np.pi / 2.0)
    r2 = np.float32(1.0 / np.sqrt(2.0))
    c6 = np.float32(1.0 / 6.0)
    c20 = np.float32(1.0 / 20.0)
    c42 = np.float32(1.0 / 42.0)
    c12 = np.float32(1.0 / 12.0)
    c30 = np.float32(1.0 / 30.0)
    c56 = np.float32(1.0 / 56.0)
    inv22 = np.float32(1.0 / 4194304.0)
    for k in range(half):
        z = _splitmix64(key + np.uint64(k))
        hi = np.int32(z >> np.uint64(40))
        lo = np.int32(z & np.uint64(0xFFFFFF))
        xs[k] = np.float32(hi) + hf  # u1 * 2^24
        quadrant = lo >> 22
        # a = quadrant pi/2 + pi/4 + d, |d| <= pi/4: Taylor series of sin d, cos d
        d = (np.float32(lo & 0x3FFFFF) * inv22 - hf) * quarter_turn
        d2 = d * d
        sd = d * (one - d2 * c6 * (one - d2 * c20 * (one - d2 * c42)))
        cd = one - d2 * hf * (one - d2 * c12 * (one - d2 * c30 * (one - d2 * c56)))
        sp = (cd + sd) * r2  # sin and cos of pi/4 + d
        cp = (cd - sd) * r2
        swap = np.float32(quadrant & 1)  # quarter turns: (c, s) -> (-s, c) -> (-c, -s) -> (s, -c)
        xx = cp + swap * (sp - cp)
        yy = sp + swap * (cp - sp)
        ca[k] = (one - two * np.float32(((quadrant + 1) >> 1) & 1)) * xx
        sa[k] = (one - two * np.float32((quadrant >> 1) & 1)) * yy
    bits = xs.view(np.int32)
    for k in range(half):
        mant[k] = (bits[k] & np.int32(0x007FFFFF)) | np.int32(0x3F800000)  # the mantissa, in [1, 2)
    m_f = mant.view(np.float32)
    ln2 = np.float32(np.log(2.0))
    sqrt2 = np.float32(np.sqrt(2.0))
    minus2 = np.float32(-2.0)
    zero = np.float32(0.0)
    c3 = np.float32(1.0 / 3.0)
    c5 = np.float32(1.0 / 5.0)
    c7 = np.float32(1.0 / 7.0)
    c9 = np.float32(1.0 / 9.0)
    bias = np.int32(127 + 24)
    for k in range(half):
        e = np.float32((bits[k] >> np.int32(23)) - bias)
        m = m_f[k]
        adj = one if m > sqrt2 else zero  # m in [sqrt(1/2), sqrt(2)): the atanh series converges fast
        m = m * (one - hf * adj)
        e += adj
        s = (m - one) / (m + one)
        s2 = s * s
        ln_m = two * s * (one + s2 * (c3 + s2 * (c5 + s2 * (c7 + s2 * c9))))
        rad[k] = np.sqrt(max(minus2 * (e * ln2 + ln_m), zero))
    first = out[:half]
    for k in range(half):
        first[k] = rad[k] * ca[k]
    second = out[half:]
    for k in range(n - half):
        second[k] = rad[k] * sa[k]


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _quantise(img, noise, std, out):  # pragma: no cover - compiled
    """out = clip(floor(255 (img + std noise) + 0.5), 0, 255) as uint8."""
    n = img.size
    src = img.reshape(n)
    dst = out.reshape(n)
    s255 = np.float32(255.0 * std)
    c255 = np.float32(255.0)
    half = np.float32(0.5)
    lo = np.float32(0.0)
    hi = np.float32(255.0)
    for p in range(n):
        v = np.floor(c255 * src[p] + s255 * noise[p] + half)
        dst[p] = np.uint8(min(max(v, lo), hi))


@nb.njit(cache=True, nogil=True)
def render_frame(
    p,
    dir_x,
    dir_z,
    tp_rel,
    heights,
    texels,
    s,
    w_rows,
    w_cols_t,
    t_rows,
    line,
    sub,
    acc,
    img,
    seed,
    frame_index,
    noise,
    work,
    out,
    tp,
    row_terms,
    row_scratch,
    col_scratch,
    pitch,
    roll,
):  # pragma: no cover - compiled
    """One frame: ``img`` (float32, noise-free) and, if ``out.size``, ``out`` (uint8).

    ``pitch`` and ``roll`` (rad) are the camera's attitude beyond its mount (0 for a level
    camera). ``dir_x, dir_z`` are the level camera's sub-row rays, ``tp`` the sub-columns' tan_psi (by
    phase), ``row_terms`` (3, Q): per sub-row the cosines of the rays' angles from the
    camera's and the body's z axes and the rays' x-z lengths (see :func:`_roll_rows`).
    ``t_rows``, ``line``, ``sub``, ``acc``, ``noise``, ``work``, ``row_scratch`` (5, Q) float64
    and ``col_scratch`` (2, NC) float32 are scratch; the noise is a pure function of (seed, frame_index, pixel).
    """
    dx, dz = pitched_rows(pitch, dir_x, dir_z, row_scratch[0], row_scratch[1])
    ra = row_scratch[2]
    rb = row_scratch[3]
    rc = row_scratch[4]
    grating = p[P_TY] == 1.0  # one texel tall: varies along x only
    rolled, sky_cols = _roll_rows(p, roll, row_terms[0], row_terms[1], row_terms[2], ra, rb, rc, grating)
    cast_rows(p[P_X0], p[P_Z0], dx, dz, heights, p[P_HX0], p[P_INV_DX], p[P_H_MAX], p[P_SLOPE], t_rows)
    if grating and not sky_cols:  # one texel tall: varies along x only (a roll does not show)
        _grating_frame(p, t_rows, dx, texels, s, w_rows, line, img)
    else:
        _sample_rows(p, t_rows, dx, tp_rel, texels, line, sub, rolled, tp, ra, rb, rc, col_scratch)
        _filter(sub, s, w_rows, w_cols_t, acc, img)
    if out.size > 0:
        std = p[P_NOISE_STD]
        if std > 0.0:
            gaussian_noise(frame_key(seed, frame_index), noise, work)
        else:
            noise[:] = 0.0
        _quantise(img, noise, std, out)


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def add_blended_rows(out, rows, j0, j1, f, weight):  # pragma: no cover - compiled
    """out[j] += weight * (rows[j0[j]] + f[j] (rows[j1[j]] - rows[j0[j]])) for every row j."""
    w = np.float32(weight)
    for j in range(out.shape[0]):
        a = rows[j0[j]]
        b = rows[j1[j]]
        fj = np.float32(f[j])
        o = out[j]
        for i in range(o.shape[0]):
            o[i] += w * (a[i] + fj * (b[i] - a[i]))
