"""numpy references for the SVGF passes (shaders/temporal, shaders/atrous, shaders/variance).

Images are (H, W, C) float64 in GL row order (row 0 at the bottom), like the textures.
The lighting signal is handled as T = (v_I (..., 4), CoCg (..., 2)); luma is the luma of
signal_irradiance on the geometric normal (app.tmath mirrors it).
"""

from __future__ import annotations

from collections.abc import Collection

import numpy as np

from app import packing, tmath
from app.settings import default
from app.shared import (
    LUMA_STOP_MIN_HISTORY,
    LUMA_STOP_RELATIVE,
    MAX_HISTORY,
    MOVED_MIN_PIXELS,
)
from app.tmath import LUMA

DEFAULT_PROJECTION = default("projection")  # the passes under test use the defaults
DEFAULT_CHROMA = default("chroma")
DEFAULT_SH_IRRADIANCE = default("sh_irradiance")


def signal_luma(v_I: np.ndarray, CoCg: np.ndarray, ng: np.ndarray, encoding: str,
                projection: str) -> np.ndarray:
    irradiance = tmath.signal_irradiance(tmath.T(v_I, CoCg), ng, ng, encoding, projection,
                                         DEFAULT_CHROMA, sh_irradiance=DEFAULT_SH_IRRADIANCE)
    return irradiance @ LUMA


def _valid(q: tuple[int, int], size: tuple[int, int], depth: float, derivative: float,
           normal: np.ndarray, mesh: float, prev: dict[str, np.ndarray]) -> bool:
    x, y = q
    w, h = size
    if x < 0 or y < 0 or x >= w or y >= h:
        return False
    if packing.edge_mesh(prev["position"][y, x, 3]) != packing.edge_mesh(mesh):
        return False
    if abs(depth - prev["linear_depth"][y, x, 0]) > 10.0 * (derivative + 1e-2 * depth):
        return False
    return float(np.dot(normal, prev["edge_normal"][y, x])) > 0.9


def clamp_signal_luma(v_I: np.ndarray, CoCg: np.ndarray, luma: float, low: float,
                      high: float) -> tuple[np.ndarray, np.ndarray]:
    """shaders/include/rectify.glsl: the whole signal scaled so its luma is in [low, high]."""
    target = min(max(luma, low), max(low, high))
    if not luma > 0 or target == luma:
        return v_I, CoCg
    return v_I * (target / luma), CoCg * (target / luma)


def linear_luma(v_I: np.ndarray, encoding: str) -> np.ndarray:
    """include/rectify.glsl linear_luma: Y for t and sh, the irradiance's luma for rgb."""
    return v_I[..., :3] @ LUMA if encoding == "rgb" else v_I[..., 3]


def _neighbours(luma: np.ndarray, linear: np.ndarray, mesh: np.ndarray, x: int,
                y: int) -> tuple[list[float], list[float]]:
    """The lumas and linear lumas of the 8 neighbours on the same mesh whose both are
    finite (the temporal pass's 3x3)."""
    h, w = luma.shape
    taps = [(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)
            if (dx or dy) and 0 <= x + dx < w and 0 <= y + dy < h
            and mesh[y + dy, x + dx] == mesh[y, x] and np.isfinite(luma[y + dy, x + dx])
            and np.isfinite(linear[y + dy, x + dx])]
    return ([float(luma[y + dy, x + dx]) for dx, dy in taps],
            [float(linear[y + dy, x + dx]) for dx, dy in taps])


def catmull_rom_weights(f: float) -> np.ndarray:
    """include/history_resample.glsl: the weights of the taps at -1, 0, 1, 2 around f."""
    return np.array([-0.5 * f ** 3 + f ** 2 - 0.5 * f, 1.5 * f ** 3 - 2.5 * f ** 2 + 1.0,
                     -1.5 * f ** 3 + 2.0 * f ** 2 + 0.5 * f, 0.5 * f ** 3 - 0.5 * f ** 2])


def _catmull_rom_history(prev: dict[str, np.ndarray], corner: np.ndarray, f: np.ndarray,
                         valid) -> tuple[np.ndarray, np.ndarray] | None:
    """The temporal pass's catmull_rom_history: the 4x4 taps' blend clamped to the range of
    the bilinear taps and |v| <= Y (t), or None where a tap of non-zero weight is invalid."""
    wx, wy = catmull_rom_weights(float(f[0])), catmull_rom_weights(float(f[1]))
    v, c, inner = np.zeros(4), np.zeros(2), []
    for j in range(4):
        for i in range(4):
            weight = wx[i] * wy[j]
            if weight == 0:
                continue
            q = (corner[0] + i - 1, corner[1] + j - 1)
            if not valid(q):
                return None
            v = v + weight * prev["v_I"][q[1], q[0]]
            c = c + weight * prev["CoCg"][q[1], q[0]]
            if i in (1, 2) and j in (1, 2):
                inner.append(q)
    taps_v = np.array([prev["v_I"][q[1], q[0]] for q in inner])
    taps_c = np.array([prev["CoCg"][q[1], q[0]] for q in inner])
    v = np.clip(v, taps_v.min(0), taps_v.max(0))
    c = np.clip(c, taps_c.min(0), taps_c.max(0))
    length = np.linalg.norm(v[:3])
    if length > v[3]:
        v[:3] *= max(v[3], 0.0) / length
    return v, c


def temporal_accumulate(cur: dict[str, np.ndarray], prev: dict[str, np.ndarray],
                        alpha: float, alpha_moments: float, encoding: str = "t",
                        projection: str = DEFAULT_PROJECTION, reset: bool = False,
                        history_clamp: float = 0.0, firefly_clamp: float = 0.0,
                        moments_nearest: bool = True,
                        catmull_rom: bool = False,
                        alpha_motion: float = default("alpha_motion")
                        ) -> dict[str, np.ndarray]:
    """cur: T_noisy v_I/CoCg, linear_depth (gbuffer_textures), normal_geometric, position,
    motion;
    prev: T_history v_I/CoCg, moments, history_length and the previous G-buffer.
    history_clamp: the history's linear luma clamped to the current 3x3's mean +- k sigma;
    firefly_clamp: the sample's luma to c x max(history luma, 8-neighbour mean);
    moments_nearest: the moments of the valid bilinear tap of largest weight;
    catmull_rom: the history (not the moments) through the 4x4 Catmull-Rom taps (t only);
    alpha_motion: the signal's blend floor where the motion vector is not zero."""
    h, w = cur["v_I"].shape[:2]
    prev = {**prev, "edge_normal": edge_normals(prev)}  # as previous_edges hold them
    out_v, out_c = cur["v_I"].copy(), cur["CoCg"].copy()
    ng = cur["normal_geometric"][..., :3]
    luma = signal_luma(cur["v_I"], cur["CoCg"], ng, encoding, projection)
    moments = np.stack([luma, luma * luma], -1)
    linear = linear_luma(cur["v_I"], encoding)
    length = np.ones((h, w))
    for y in range(h):
        for x in range(w):
            mesh = cur["position"][y, x, 3]
            if reset or mesh <= 0:
                continue
            depth, derivative = cur["linear_depth"][y, x, 0], stored_derivative(cur)[y, x]
            args = (depth, derivative, ng[y, x], mesh, prev)
            previous = np.array([x + 0.5, y + 0.5]) + cur["motion"][y, x, :2]
            base = previous - 0.5
            corner = np.floor(base).astype(int)
            f = base - corner
            taps = []
            for oy in (0, 1):
                for ox in (0, 1):
                    weight = (f[0] if ox else 1 - f[0]) * (f[1] if oy else 1 - f[1])
                    q = (corner[0] + ox, corner[1] + oy)
                    if weight > 0 and _valid(q, (w, h), *args):
                        taps.append((q, weight))
            bilinear = sum(wt for _, wt in taps) >= 1e-3
            if not bilinear:
                nearest = np.floor(previous).astype(int)
                taps = [((nearest[0] + dx, nearest[1] + dy), 1.0)
                        for dy in (-1, 0, 1) for dx in (-1, 0, 1)
                        if _valid((nearest[0] + dx, nearest[1] + dy), (w, h), *args)]
            total = sum(wt for _, wt in taps)
            if total < 1e-3:
                continue
            def gather(name: str, taps=taps, total=total) -> np.ndarray:
                return sum(wt * prev[name][q[1], q[0]] for q, wt in taps) / total
            n = min(float(gather("history_length")[0]) + 1.0, MAX_HISTORY)
            moved = float(np.linalg.norm(cur["motion"][y, x, :2])) > MOVED_MIN_PIXELS
            a = max(1.0 / n, max(alpha, alpha_motion) if moved else alpha)
            am = max(1.0 / n, alpha_moments)
            hv, hc = gather("v_I"), gather("CoCg")
            sharp = (_catmull_rom_history(prev, corner, f,
                                          lambda q, args=args: _valid(q, (w, h), *args))
                     if catmull_rom and bilinear else None)
            if sharp is not None:
                hv, hc = sharp
            sv, sc, sl = cur["v_I"][y, x], cur["CoCg"][y, x], float(luma[y, x])
            near, near_linear = _neighbours(luma, linear, cur["position"][..., 3], x, y)
            if history_clamp > 0:
                sy = float(linear[y, x])
                window = near_linear + ([sy] if np.isfinite(sy) else [])
                mean = float(np.mean(window)) if window else 0.0
                sigma = np.sqrt(max(float(np.mean(np.square(window))) - mean ** 2, 0.0)
                                if window else 0.0)
                hv, hc = clamp_signal_luma(hv, hc, float(linear_luma(hv, encoding)),
                                           mean - history_clamp * sigma,
                                           mean + history_clamp * sigma)
            hl = float(signal_luma(hv, hc, ng[y, x], encoding, projection))
            if firefly_clamp > 0:
                reference = max(hl, float(np.mean(near)) if near else 0.0)
                sv, sc = clamp_signal_luma(sv, sc, sl, 0.0, firefly_clamp * reference)
                sl = float(signal_luma(sv, sc, ng[y, x], encoding, projection))
                moments[y, x] = [sl, sl * sl]
            out_v[y, x] = hv + (sv - hv) * a
            out_c[y, x] = hc + (sc - hc) * a
            previous_moments = gather("moments")[:2]
            if moments_nearest and bilinear:
                q = max(taps, key=lambda tap: tap[1])[0]  # the first of equal weights
                previous_moments = prev["moments"][q[1], q[0], :2]
            moments[y, x] = previous_moments + (moments[y, x] - previous_moments) * am
            length[y, x] = n
    return {"v_I": out_v, "CoCg": out_c, "moments": moments, "history_length": length}


def spatial_moment_variance(moments: np.ndarray, gbuffer: dict[str, np.ndarray],
                            sigma_z: float, sigma_n: float, radius: int) -> np.ndarray:
    """shaders/variance/variance_estimate.comp spatial_moment_variance: E[l^2] - E[l]^2 of
    the moments over the (2 radius + 1)^2 window on the same mesh, edge-stopped by depth,
    normal and a wide luminance phi (10 x the centre's mean luma)."""
    h, w = moments.shape[:2]
    ng = edge_normals(gbuffer)
    mesh = packing.edge_mesh(gbuffer["position"][..., 3])
    depth = gbuffer["linear_depth"][..., 0]
    derivative = stored_derivative(gbuffer)
    out = np.zeros((h, w))
    for y in range(h):
        for x in range(w):
            total, weight_sum = np.zeros(2), 0.0
            centre = moments[y, x, 0]
            for dy in range(-radius, radius + 1):
                for dx in range(-radius, radius + 1):
                    qx, qy = x + dx, y + dy
                    if not (0 <= qx < w and 0 <= qy < h) or mesh[qy, qx] != mesh[y, x]:
                        continue
                    phi_z = max(derivative[y, x], 1e-8) * sigma_z * np.hypot(dx, dy)
                    wz = abs(depth[y, x] - depth[qy, qx]) / phi_z if phi_z > 0 else 0.0
                    wl = abs(centre - moments[qy, qx, 0]) / (10.0 * (centre + 1e-4))
                    wn = min(max(float(np.dot(ng[y, x], ng[qy, qx])), 0.0), 1.0) ** sigma_n
                    k = np.exp(-max(wl, 0.0) - max(wz, 0.0)) * wn
                    total += k * moments[qy, qx, :2]
                    weight_sum += k
            mean = total / max(weight_sum, 1e-12)
            out[y, x] = max(mean[1] - mean[0] ** 2, 0.0)
    return out


B3 = np.array([1 / 16, 1 / 4, 3 / 8, 1 / 4, 1 / 16])
# settings.atrous_kernel's taps per axis
ATROUS_KERNELS = {"5x5": B3, "3x3": np.array([1 / 4, 1 / 2, 1 / 4])}


def gbuffer_textures(gbuffer: dict[str, np.ndarray],
                     wanted: Collection[str] | None = None) -> dict[str, np.ndarray]:
    """The G-buffer's textures of a numpy G-buffer whose linear_depth (H, W, 2) is the view
    depth and its derivative: the packed edges (the depth in x) and the derivative (r16f),
    beside the normal and position it has; only those a pass reads where `wanted` (its
    inputs) is given."""
    textures = {**{k: gbuffer[k] for k in ("normal_geometric", "position") if k in gbuffer},
                "edges": pack_edges(gbuffer),
                "depth_derivative": gbuffer["linear_depth"][..., 1:2]}
    return textures if wanted is None else {k: v for k, v in textures.items() if k in wanted}


def stored_derivative(gbuffer: dict[str, np.ndarray]) -> np.ndarray:
    """The depth derivative (H, W) as its r16f texture holds it."""
    return gbuffer["linear_depth"][..., 1].astype(np.float16).astype(np.float64)


def pack_edges(gbuffer: dict[str, np.ndarray]) -> np.ndarray:
    """include/edges.glsl's pack_edge per pixel, (H, W, 4) float32 (app/packing.py); a
    G-buffer read back from a render has its own (packed from the unrounded normal)."""
    if "edges" in gbuffer:
        return np.asarray(gbuffer["edges"], np.float32)
    return packing.pack_edges(gbuffer["linear_depth"][..., 0], gbuffer["normal_geometric"][..., :3],
                              gbuffer["position"][..., 3])


def edge_normals(gbuffer: dict[str, np.ndarray]) -> np.ndarray:
    """The geometric normals as the edge stops read them: through the packed edges."""
    return packing.unpack_edges(pack_edges(gbuffer))[1].astype(np.float64)


def atrous_step(v_I: np.ndarray, CoCg: np.ndarray, variance: np.ndarray,
                gbuffer: dict[str, np.ndarray], step: int, sigma_z: float, sigma_n: float,
                sigma_l: float, encoding: str = "t", projection: str = DEFAULT_PROJECTION,
                only: np.ndarray | None = None, kernel: str = "5x5", luma_stop_own: float = 0.0,
                history_length: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """only: a (H, W) mask of the pixels to compute (others keep their input);
    luma_stop_own: settings.luma_stop_own (0: the blurred variance alone), where
    history_length (H, W) is at least LUMA_STOP_MIN_HISTORY (None: everywhere)."""
    taps = ATROUS_KERNELS[kernel]
    radius = len(taps) // 2
    h, w = v_I.shape[:2]
    ng = edge_normals(gbuffer)  # the taps' normals and lumas come from the packed edges
    mesh = gbuffer["position"][..., 3]
    depth = gbuffer["linear_depth"][..., 0]
    derivative = stored_derivative(gbuffer)
    luma = signal_luma(v_I, CoCg, ng, encoding, projection)
    out_v, out_c, out_var = v_I.copy(), CoCg.copy(), variance.copy()
    gauss = np.array([1 / 8, 1 / 4, 1 / 8])
    for y in range(h):
        for x in range(w):
            if mesh[y, x] <= 0 or (only is not None and not only[y, x]):
                continue
            blur, blur_w = 0.0, 0.0
            for dy in (-1, 0, 1):
                for dx in (-1, 0, 1):
                    if 0 <= x + dx < w and 0 <= y + dy < h:
                        k = gauss[dx + 1] * gauss[dy + 1]
                        blur += k * variance[y + dy, x + dx]
                        blur_w += k
            guide = blur / blur_w
            own, centre = variance[y, x], luma[y, x]
            long = history_length is None or history_length[y, x] >= LUMA_STOP_MIN_HISTORY
            if luma_stop_own > 0 and own > 0 and centre > 0 and long:
                relative = own / (centre * centre * LUMA_STOP_RELATIVE ** 2)
                guide = min(guide, luma_stop_own * own * (1 + relative))
            phi_l = sigma_l * np.sqrt(max(guide, 0.0) + 1e-10)
            phi_z = max(derivative[y, x], 1e-8) * sigma_z * step
            sv, sc, sw, svar = np.zeros(4), np.zeros(2), 0.0, 0.0
            for dy in range(-radius, radius + 1):
                for dx in range(-radius, radius + 1):
                    qx, qy = x + dx * step, y + dy * step
                    if not (0 <= qx < w and 0 <= qy < h) or mesh[qy, qx] <= 0:
                        continue
                    k = taps[dx + radius] * taps[dy + radius]
                    if dx or dy:
                        wn = max(float(np.dot(ng[y, x], ng[qy, qx])), 0.0) ** sigma_n
                        pz = phi_z * np.hypot(dx, dy)
                        wz = abs(depth[y, x] - depth[qy, qx]) / pz if pz > 0 else 0.0
                        wl = abs(luma[y, x] - luma[qy, qx]) / phi_l
                        k *= np.exp(-max(wl, 0.0) - max(wz, 0.0)) * wn
                    sv += k * v_I[qy, qx]
                    sc += k * CoCg[qy, qx]
                    sw += k
                    svar += k * k * variance[qy, qx]
            out_v[y, x], out_c[y, x], out_var[y, x] = sv / sw, sc / sw, svar / sw ** 2
    return out_v, out_c, out_var

