#!/usr/bin/env python3
"""The Cycles-truth table of docs/accuracy.md: the method, the directional baseline and Cycles'
shadow-catcher composite against Cycles' truth, per region, in relMSE and HDR-FLIP.

    python3 scripts/cycles_truth_report.py [--spp 512] [--bin target/release/lightdepth]

Needs numpy, OpenEXR and flip-evaluator (pip install numpy OpenEXR flip-evaluator). The regions
are those of tests/cycles_truth.rs (which gates the method's relMSE): the truth's object index
picks the objects (3-5) and the mirror ball (2); floor pixels (1) whose 5x5-blurred luminance
differs from the plate's by more than 8% are the floor the objects change, by less than 1.5%
the floor they leave alone. relMSE is lightdepth's (`compare`): (x - y)^2 / (y^2 + 0.01) over
pixels and channels; HDR-FLIP is the mean of the FLIP map over the region's pixels."""
import argparse
import os
import subprocess
import sys

import numpy as np
import OpenEXR
import flip_evaluator

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIX = os.path.join(ROOT, "tests/fixtures/cycles_truth")
SCENE = os.path.join(ROOT, "scenes/validation/cycles_room.toml")


def read(path):
    with OpenEXR.File(path, separate_channels=True) as f:
        ch = f.parts[0].channels
        get = lambda n: np.asarray(ch[n].pixels, dtype=np.float32)
        rgb = np.stack([get(c) for c in "RGB"], axis=-1)
        return rgb, (get("A") if "A" in ch else None)


def blurred_luminance(rgb):
    y = rgb @ np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)
    p = np.pad(y, 2, mode="edge")
    h, w = y.shape
    return sum(p[dy:dy + h, dx:dx + w] for dy in range(5) for dx in range(5)) / 25.0


def regions(truth, index, plate):
    t, p = blurred_luminance(truth), blurred_luminance(plate)
    change = np.abs(t - p) / np.maximum(p, 1e-3)
    k = np.rint(index).astype(int)
    floor = k == 1
    return {
        "objects": (k >= 3) & (k <= 5),
        "mirror ball": k == 2,
        "floor changed": floor & (change > 0.08),
        "floor untouched": floor & (change < 0.015),
    }


def rel_mse(test, ref, sel):
    d = (test[sel] - ref[sel]).astype(np.float64)
    return float(np.mean(d * d / (ref[sel].astype(np.float64) ** 2 + 1e-2)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--spp", type=int, default=512)
    ap.add_argument("--bin", default=os.path.join(ROOT, "target/release/lightdepth"))
    args = ap.parse_args()
    out = os.path.join(ROOT, "out/cycles-truth")
    os.makedirs(out, exist_ok=True)
    rows = []
    for camera in ("capture", "displaced"):
        truth, index = read(f"{FIX}/truth_{camera}.exr")
        plate, _ = read(f"{FIX}/plate_{camera}.exr")
        candidates = {"Cycles shadow catcher": read(f"{FIX}/catcher_{camera}.exr")[0]}
        for lighting in ("light-depth", "directional"):
            path = f"{out}/{lighting}_{camera}.exr"
            subprocess.run([args.bin, "render", SCENE, "--camera", camera, "--lighting", lighting,
                            "--spp", str(args.spp), "-q", "-o", path], check=True)
            candidates[{"light-depth": "lightdepth (method)", "directional": "lightdepth directional"}[lighting]] = read(path)[0]
        regs = regions(truth, index, plate)
        for name, img in candidates.items():
            flip_map, _, _ = flip_evaluator.evaluate(truth, np.maximum(img, 0.0), "HDR", applyMagma=False)
            flip_map = np.asarray(flip_map).reshape(truth.shape[:2])
            cells = []
            for r, sel in regs.items():
                cells.append(f"{rel_mse(img, truth, sel):.2e} / {float(np.mean(flip_map[sel])):.3f}")
            t_mean = float(np.mean(truth[regs['floor untouched']]))
            bias = float(np.mean(img[regs["floor untouched"]])) / t_mean - 1.0
            rows.append(f"| {camera} | {name} | " + " | ".join(cells) + f" | {bias:+.1%} |")
    print("| camera | render | " + " | ".join(regs) + " | untouched floor bias |")
    print("|---|---|" + "---|" * (len(regs) + 1))
    print("\n".join(rows))
    print(f"(relMSE / HDR-FLIP; lightdepth at {args.spp} spp)", file=sys.stderr)


if __name__ == "__main__":
    main()
