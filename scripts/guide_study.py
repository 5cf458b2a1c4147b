"""Which guide shape could fit the animated scene's hemisphere light? A numpy study with
embreex, apart from the renderer (docs/bench/sampling.md, "A histogram guide (stop 25)").

The scene as assets/scenes/animated.toml builds it (the bunny scaled 6 and moved, the 12 m
floor), bounces 0: a hemisphere ray brings the gradient sky's luma (LUMA) where it escapes
and 0 where it hits. Points: --points on the bunny (area-weighted) and as many on the floor
within 1.5 m of it, each with its face normal. Per point, K = 4096 cosine samples give the
truth E and a converged guide; M of them (--learn) a learned one. Each guide is then scored
by the per-sample relative variance of the estimator L cos / pdf over 256 fresh samples
from its mixture, var / (E^2 + 0.01), averaged over the points (the noisy frame's relMSE at
1 spp is that average), as cosine's over the guide's (above 1: better than cosine):
- vmf: one lobe fitted as the shader's guided does (axis v/|v|, kappa from R = |v|/Y by
  Banerjee et al.; no noise correction), weight R (1 - defensive), the rest cosine;
- R x S histograms: bins of equal cosine measure (sin^2 theta in R rings, phi in S
  sectors), cosine-warped within each, the shares' posterior mean under --prior
  pseudo-samples of effective sample size (as app/sampling.py guide_from_bins), the rest
  even (cosine).

    PYTHONPATH=. .venv/bin/python scripts/guide_study.py [--points 200] [--learn 144]
"""

from __future__ import annotations

import argparse

import numpy as np
import trimesh
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from app.paths import ASSET_DIR
from app.shared import LUMA

ZENITH, HORIZON, GROUND = (np.array(c) @ np.array(LUMA) for c in (
    (0.2, 0.35, 0.75), (0.55, 0.6, 0.7), (0.1, 0.09, 0.08)))
SHAPES = ((4, 4), (2, 8), (8, 8), (2, 4), (1, 8))
SAMPLES = 256


def basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The shader's basis_around (Duff et al. 2017) for each row of n: t, b."""
    s = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1 / (s + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    return (np.stack([1 + s * n[:, 0] ** 2 * a, s * b, -s * n[:, 0]], 1),
            np.stack([b, s + n[:, 1] ** 2 * a, -n[:, 1]], 1))


class Study:
    def __init__(self, points: int, rng: np.random.Generator) -> None:
        bunny = trimesh.load(ASSET_DIR / "meshes/bunny/bunny_16k.ply")
        triangles = (bunny.vertices * 6.0 + [0.1, -0.2, 0.009])[bunny.faces]
        floor = np.array([[[-6, 0, -6], [6, 0, 6], [6, 0, -6]], [[-6, 0, -6], [-6, 0, 6],
                                                                 [6, 0, 6]]], float)
        self.scene = rtcore_scene.EmbreeScene()
        TriangleMesh(self.scene, np.concatenate([triangles, floor]).astype(np.float32))
        faces = rng.choice(len(bunny.faces), points, p=bunny.area_faces / bunny.area)
        r1, r2 = np.sqrt(rng.random(points))[:, None], rng.random(points)[:, None]
        on_bunny = (triangles[faces, 0] * (1 - r1) + triangles[faces, 1] * r1 * (1 - r2)
                    + triangles[faces, 2] * r1 * r2)
        angle, radius = rng.random(points) * 2 * np.pi, 0.2 + 1.3 * np.sqrt(rng.random(points))
        on_floor = np.stack([radius * np.cos(angle), np.zeros(points), radius * np.sin(angle)], 1)
        self.p = np.concatenate([on_bunny, on_floor])
        self.n = np.concatenate([bunny.face_normals[faces], np.tile([0.0, 1.0, 0.0],
                                                                    (points, 1))])
        self.t, self.b = basis(self.n)
        self.rng = rng

    def world(self, x, y, z) -> np.ndarray:
        return (self.t[:, None] * x[..., None] + self.b[:, None] * y[..., None]
                + self.n[:, None] * z[..., None])

    def radiance(self, dirs: np.ndarray) -> np.ndarray:
        """(points, k, 3) directions -> the luma each brings (0 where it hits)."""
        k = dirs.shape[1]
        origins = np.repeat(self.p + 1e-4 * self.n, k, 0).astype(np.float32)
        d = dirs.reshape(-1, 3)
        hit = np.asarray(self.scene.run(origins, d.astype(np.float32)))
        y = np.clip(d[:, 1], -1, 1)
        sky = np.where(y >= 0, HORIZON + (ZENITH - HORIZON) * y, HORIZON + (GROUND - HORIZON) * -y)
        return np.where(hit < 0, sky, 0.0).reshape(len(self.p), k)

    def cosine(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """sample_cosine's directions for u (points, k, 2), and cos theta."""
        r, phi = np.sqrt(u[..., 0]), 2 * np.pi * u[..., 1]
        z = np.sqrt(np.maximum(1 - u[..., 0], 0))
        return self.world(r * np.cos(phi), r * np.sin(phi), z), z


def relative_variance(values: np.ndarray, truth: np.ndarray) -> float:
    return float(np.mean(values.var(1) / (truth ** 2 + 1e-2)))


def vmf_score(study: Study, v, y_mean, defensive: float, truth) -> float:
    n_pts = len(study.p)
    r = np.clip(np.linalg.norm(v, axis=1) / np.maximum(y_mean, 1e-12), 0, 0.999)
    kappa = np.clip(r * (3 - r ** 2) / (1 - r ** 2), 1e-3, 64)[:, None]
    axis = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
    lobe = (r * (1 - defensive))[:, None]
    u = study.rng.random((n_pts, SAMPLES, 3))
    c = np.clip(1 + np.log(u[..., 0] + (1 - u[..., 0]) * np.exp(-2 * kappa)) / kappa, -1, 1)
    s, phi = np.sqrt(1 - c * c), 2 * np.pi * u[..., 1]
    at, ab = basis(axis)
    from_lobe = (at[:, None] * (s * np.cos(phi))[..., None] + ab[:, None] * (s * np.sin(phi))[
        ..., None] + axis[:, None] * c[..., None])
    from_cosine, _ = study.cosine(study.rng.random((n_pts, SAMPLES, 2)))
    dirs = np.where((u[..., 2:] < lobe[..., None]), from_lobe, from_cosine)
    cz = (dirs * study.n[:, None]).sum(-1)
    vmf = kappa / (2 * np.pi * (1 - np.exp(-2 * kappa))) * np.exp(
        kappa * ((dirs * axis[:, None]).sum(-1) - 1))
    pdf = lobe * vmf + (1 - lobe) * np.maximum(cz, 0) / np.pi
    values = np.where(cz > 0, study.radiance(dirs) * cz / np.maximum(pdf, 1e-12), 0)
    return relative_variance(values, truth)


def histogram_score(study: Study, u, y, shape, prior: float, defensive: float, truth) -> float:
    rings, sectors = shape
    bins = rings * sectors
    n_pts, m = y.shape
    index = (np.minimum((u[..., 0] * rings).astype(int), rings - 1) * sectors
             + np.minimum((u[..., 1] * sectors).astype(int), sectors - 1))
    means = np.zeros((n_pts, bins))
    np.add.at(means, (np.repeat(np.arange(n_pts), m), index.ravel()), y.ravel() / m)
    total = means.sum(1, keepdims=True)
    m2 = (y ** 2).mean(1, keepdims=True)
    evidence = np.minimum(m * total ** 2 / np.maximum(m2, 1e-30), m)
    learned = (1 - defensive) * evidence / (evidence + prior)
    p = np.where(total > 0, means * learned / np.maximum(total, 1e-30) + (1 - learned) / bins,
                 1 / bins)
    cdf = np.cumsum(p, 1)
    pick = study.rng.random((n_pts, SAMPLES))
    b = np.minimum((pick[..., None] >= cdf[:, None, :-1]).sum(-1), bins - 1)
    cell = np.stack([b // sectors, b % sectors], -1)
    dirs, z = study.cosine((cell + study.rng.random((n_pts, SAMPLES, 2))) / np.array(shape))
    pdf = z / np.pi * bins * np.take_along_axis(p, b, 1)
    values = np.where(z > 0, study.radiance(dirs) * z / np.maximum(pdf, 1e-12), 0)
    return relative_variance(values, truth)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=200)
    parser.add_argument("--learn", type=int, nargs="+", default=[4096, 144])
    parser.add_argument("--prior", type=float, nargs="+", default=[16.0])
    parser.add_argument("--defensive", type=float, nargs="+", default=[0.5])
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    study = Study(args.points, np.random.default_rng(args.seed))
    u = study.rng.random((len(study.p), 4096, 2))
    dirs, _ = study.cosine(u)
    y = np.pi * study.radiance(dirs)  # luma(L cos / pdf) under cosine
    truth = y.mean(1)
    cosine = relative_variance(np.pi * study.radiance(study.cosine(
        study.rng.random((len(study.p), SAMPLES, 2)))[0]), truth)
    print(f"{len(study.p)} points; cosine's per-sample relative variance {cosine:.4f}\n")
    print("| guide | learned from | defensive | prior | cosine's / this |\n|---|---|---|---|---|")
    for m in args.learn:
        ym, um = y[:, :m], u[:, :m]
        v = (ym[..., None] * dirs[:, :m]).mean(1)
        for defensive in args.defensive:
            score = vmf_score(study, v, ym.mean(1), defensive, truth)
            print(f"| one vMF lobe | {m} | {defensive:g} | - | {cosine / score:.2f} |")
            for shape in SHAPES:
                for prior in args.prior:
                    score = histogram_score(study, um, ym, shape, prior, defensive, truth)
                    print(f"| {shape[0]} x {shape[1]} histogram | {m} | {defensive:g} | "
                          f"{prior:g} | {cosine / score:.2f} |", flush=True)


if __name__ == "__main__":
    main()
