#!/usr/bin/env python3
"""Cross-check lightdepth against Mitsuba 3 (variant scalar_rgb) on an all-synthetic scene.

Both renderers get the same triangles (lightdepth exports its tessellated meshes as PLY), the
same materials, camera, resolution, samples per pixel, bounce limit and thread count. Reported:
each renderer's render time and samples per second (median of --runs runs), and the mean pixel
value of each image with the tolerance the noise allows.

    pip install mitsuba
    python3 scripts/mitsuba_compare.py [scenes/mitsuba_compare.toml] [--spp 64] [--threads 2]

Mapping: lightdepth's max_bounces (pbrt's maxdepth: 1 = direct light) is Mitsuba's
max_depth - 1; roughness r is GGX alpha r^2 in both; emitters are one-sided in Mitsuba, so the
shared scene keeps the back of its lamp out of view and unlit. Mitsuba always gets its
`independent` sampler; the shared scene sets lightdepth's `sampler = "independent"` to match.
Both write an RGBA image: Mitsuba's film holds RGB and alpha, and lightdepth renders with
`--passes beauty` unless --passes all asks for its other passes too (depth, normal, albedo,
shadow, delta, plate), which Mitsuba does not compute.
"""
import argparse
import pathlib
import re
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent


def rgb(v):
    return [float(v)] * 3 if isinstance(v, (int, float)) else [float(x) for x in v]


def conductor_eta_k(mat, presets):
    if "preset" in mat:
        return presets[mat["preset"]]
    return rgb(mat["eta"]), rgb(mat["k"])


def mitsuba_bsdf(mat, presets, base):
    t = mat["type"]
    if t == "diffuse" and "albedo_texture" in mat:
        if rgb(mat.get("albedo", 1.0)) != [1.0, 1.0, 1.0]:
            raise SystemExit("a textured albedo with a colour factor has no Mitsuba mapping here")
        import mitsuba as mi
        T = mi.ScalarTransform4f
        # Mitsuba's bitmap puts uv (0, 0) at the image's top-left; lightdepth's (and the PLY's)
        # at its bottom-left: v -> 1 - v.
        return {"type": "diffuse", "reflectance": {
            "type": "bitmap", "filename": str((base / mat["albedo_texture"]).resolve()),
            "filter_type": "bilinear", "wrap_mode": "repeat",
            "to_uv": T().translate([0.0, 1.0, 0.0]) @ T().scale([1.0, -1.0, 1.0])}}
    if t == "diffuse":
        return {"type": "diffuse", "reflectance": {"type": "rgb", "value": rgb(mat.get("albedo", 0.8))}}
    if t == "emissive":
        return {"type": "diffuse", "reflectance": {"type": "rgb", "value": rgb(mat.get("albedo", 0.0))}}
    if t == "mirror":
        return {"type": "conductor", "material": "none",
                "specular_reflectance": {"type": "rgb", "value": rgb(mat.get("reflectance", 1.0))}}
    if t == "dielectric":
        ior, r = float(mat.get("ior", 1.5)), float(mat.get("roughness", 0.0))
        if r * r < 1e-3:
            return {"type": "dielectric", "int_ior": ior, "ext_ior": 1.0}
        return {"type": "roughdielectric", "distribution": "ggx", "alpha": r * r, "sample_visible": True,
                "int_ior": ior, "ext_ior": 1.0}
    if t == "conductor":
        eta, k = conductor_eta_k(mat, presets)
        r = float(mat.get("roughness", 0.0))
        base = {"eta": {"type": "rgb", "value": eta}, "k": {"type": "rgb", "value": k}}
        if r * r < 1e-3:
            return {"type": "conductor", **base}
        return {"type": "roughconductor", "distribution": "ggx", "alpha": r * r, "sample_visible": True, **base}
    raise SystemExit(f"material type {t} has no Mitsuba mapping")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene", nargs="?", default=str(ROOT / "scenes/mitsuba_compare.toml"))
    ap.add_argument("--spp", type=int, default=None)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--lightdepth", default=str(ROOT / "target/release/lightdepth"))
    ap.add_argument("--out", default=str(ROOT / "out/mitsuba"))
    ap.add_argument("--passes", choices=["beauty", "all"], default="beauty",
                    help="lightdepth's pass set (beauty: RGBA, what Mitsuba's film holds)")
    args = ap.parse_args()

    import drjit as dr
    import mitsuba as mi
    mi.set_variant("scalar_rgb")
    dr.set_thread_count(args.threads)

    scene_path = pathlib.Path(args.scene)
    sc = tomllib.loads(scene_path.read_text())
    r = sc.get("render", {})
    w, h = int(r.get("width", 640)), int(r.get("height", 360))
    spp = args.spp or int(r.get("spp", 64))
    max_bounces = int(r.get("max_bounces", 8))
    rr_depth = int(r.get("rr_depth", 3))
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    # The exact triangles lightdepth renders, and its conductor presets.
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([args.lightdepth, "export-meshes", str(scene_path), "-o", tmp], check=True)
        presets = {}
        for line in (pathlib.Path(tmp) / "presets.txt").read_text().splitlines():
            name, *v = line.split()
            v = [float(x) for x in v]
            presets[name] = (v[0:3], v[3:6])
        shapes = {}
        for i, m in enumerate(sc["mesh"]):
            mat = sc["materials"][m["material"]]
            shape = {"type": "ply", "filename": str(pathlib.Path(tmp) / f"mesh_{i:03}.ply"),
                     "bsdf": mitsuba_bsdf(mat, presets, scene_path.parent)}
            if mat["type"] == "emissive":
                shape["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": rgb(mat["radiance"])}}
            shapes[f"mesh_{i}"] = shape
        # The camera as lightdepth resolved it (focal length → fov, f-number → aperture radius).
        cam = {}
        for line in (pathlib.Path(tmp) / "camera.txt").read_text().splitlines():
            key, *v = line.split()
            cam[key] = v[0] if key in ("type", "fov_axis") else [float(x) for x in v]
        if cam["type"] != "perspective":
            raise SystemExit("the comparison needs a perspective camera")
        T = mi.ScalarTransform4f
        sensor = {"type": "perspective"}
        if "aperture_radius" in cam:
            # Mitsuba's thin lens: the same disk of radius aperture_radius, focused on the plane
            # focus_distance along the view axis.
            sensor = {"type": "thinlens", "aperture_radius": cam["aperture_radius"][0],
                      "focus_distance": cam["focus_distance"][0]}
        scene_dict = {
            "type": "scene",
            "integrator": {"type": "path", "max_depth": max_bounces + 1, "rr_depth": rr_depth + 1},
            "sensor": {
                **sensor,
                "fov": cam["fov"][0], "fov_axis": cam["fov_axis"],
                "to_world": T().look_at(origin=cam["position"], target=cam["look_at"], up=cam["up"]),
                "film": {"type": "hdrfilm", "width": w, "height": h, "rfilter": {"type": "box"}, "pixel_format": "rgb"},
                "sampler": {"type": "independent", "sample_count": spp},
            },
            **shapes,
        }
        scene = mi.load_dict(scene_dict)

    # Interleaved runs, so that load from other processes hits both renderers alike.
    mi_times, ld_times, mi_img, ld_exr = [], [], None, out / "lightdepth.exr"
    for run in range(args.runs):
        t0 = time.perf_counter()
        img = mi.render(scene, spp=spp, seed=run)
        mi_times.append(time.perf_counter() - t0)
        if mi_img is None:
            mi_img = np.array(img)
        p = subprocess.run([args.lightdepth, "render", str(scene_path), "-o", str(ld_exr), "--spp", str(spp),
                            "--threads", str(args.threads), "--seed", str(run), "--lighting", "full",
                            "--passes", args.passes, "--noise-threshold", "0"],
                           capture_output=True, text=True, check=True)
        ld_times.append(float(re.search(r"lightdepth: ([0-9.]+) s,", p.stderr).group(1)))
    # Mitsuba's OpenEXR reader and writer wait forever on their thread pool when Dr.Jit has one
    # thread (--threads 1): the images are read and written after the timed runs, with two.
    dr.set_thread_count(max(args.threads, 2))
    ld_img = read_exr_rgb(ld_exr)
    mi.Bitmap(mi_img).write(str(out / "mitsuba.exr"))

    samples = w * h * spp
    mi_t, ld_t = statistics.median(mi_times), statistics.median(ld_times)
    # Mean pixel value per channel and its standard error from the pixel spread (both images are
    # independent estimates; the error of a mean over many pixels is dominated by per-pixel noise).
    def mean_se(img):
        flat = img.reshape(-1, 3).astype(np.float64)
        return flat.mean(0), flat.std(0) / np.sqrt(len(flat))
    (mm, ms), (lm, ls) = mean_se(mi_img), mean_se(ld_img)
    diff = lm - mm
    sigma = np.sqrt(ms ** 2 + ls ** 2)
    print(f"scene        {scene_path.name}  {w}x{h}, {spp} spp, max_bounces {max_bounces}, {args.threads} threads, lightdepth passes: {args.passes}")
    print(f"mitsuba      median {mi_t:.2f} s  ({samples / mi_t / 1e6:.3f} Msamples/s)  runs {['%.2f' % t for t in mi_times]}")
    print(f"lightdepth   median {ld_t:.2f} s  ({samples / ld_t / 1e6:.3f} Msamples/s)  runs {['%.2f' % t for t in ld_times]}")
    print(f"speed-up     {mi_t / ld_t:.2f}x median, {min(mi_times) / min(ld_times):.2f}x best run against best run")
    # Each Mitsuba run and the lightdepth run right after it share the machine's load of that
    # moment: the median of the pairs' ratios is less sensitive to load that drifts during the runs.
    pairs = [m / l for m, l in zip(mi_times, ld_times)]
    print(f"paired       {statistics.median(pairs):.2f}x median of the {len(pairs)} adjacent pairs' ratios {['%.2f' % r for r in pairs]}")
    print(f"mean RGB     mitsuba {np.round(mm, 5)}  lightdepth {np.round(lm, 5)}")
    print(f"difference   {np.round(diff / mm * 100, 3)} %  ({np.round(np.abs(diff) / sigma, 2)} sigma)")
    ok = bool(np.all(np.abs(diff) <= np.maximum(4 * sigma, 0.01 * mm)))
    print(f"agreement    {'within' if ok else 'OUTSIDE'} tolerance (4 sigma of the pixel noise, or 1% of the mean)")
    chi2, n = block_chi2(ld_img, mi_img)
    blocks_ok = chi2 <= CHI2_LIMIT
    print(f"blocks       chi2/dof {chi2:.2f} over {n} blocks of 8x8 pixels and 3 channels: "
          f"{'within' if blocks_ok else 'OUTSIDE'} the limit {CHI2_LIMIT} (about 1 when the images agree block by "
          f"block: their layout, shading, textures and blur, not only the mean)")
    return 0 if ok and blocks_ok else 1


# The block chi-square of two renders with the same expectation: 0.94-1.08 on the three scenes
# (fireflies' heavy tails push it a little above 1); a texture flipped gave 6093, a pinhole
# against a thin lens 2.47, a focus 0.5 units off 1.99.
CHI2_LIMIT = 1.5


def block_chi2(a, b, size=8):
    """Mean of (block mean of a - b)^2 over its standard error^2, over 8x8 blocks and channels.

    The error comes from the spread of the per-pixel differences inside the block, where the two
    images' shared structure cancels, so it is the noise of both renderers alone. Equal
    expectations give about 1 (a little more for heavy-tailed noise such as caustic fireflies);
    a shifted edge, a different blur or a wrong texture shows as blocks far above it."""
    h, w = (a.shape[0] // size) * size, (a.shape[1] // size) * size
    d = (a[:h, :w] - b[:h, :w]).astype(np.float64).reshape(h // size, size, w // size, size, 3)
    mean = d.mean(axis=(1, 3))
    se2 = d.var(axis=(1, 3), ddof=1) / (size * size)
    keep = se2 > 0
    return float(np.mean(mean[keep] ** 2 / se2[keep])), int(keep.sum() // 3)


def read_exr_rgb(path):
    import mitsuba as mi
    # The root layer of lightdepth's EXR holds R, G, B, A and Z; pick the colour by name.
    root = dict(mi.Bitmap(str(path)).split())["<root>"]
    names = [root.struct_()[i].name for i in range(root.channel_count())]
    arr = np.array(root)
    return np.stack([arr[..., names.index(c)] for c in ("R", "G", "B")], axis=-1)


if __name__ == "__main__":
    sys.exit(main())
