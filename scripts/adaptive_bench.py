#!/usr/bin/env python3
"""What accuracy costs in time, with and without adaptive sampling.

Renders a scene (default: scenes/default.toml) at fixed sample counts and with adaptive sampling
at several noise thresholds, each configuration `--runs` times interleaved (the machine is shared,
so the figure reported is the median render time as lightdepth prints it), and compares each
image with a converged reference (rendered once with `--ref-spp` samples and another seed, kept
in the output folder) by relative MSE, as `lightdepth compare` computes it.

    python3 scripts/adaptive_bench.py [SCENE] [--runs 3] [--ref-spp 1024]
"""
import argparse
import pathlib
import re
import statistics
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent


def render(ld, scene, out, args):
    p = subprocess.run([ld, "render", str(scene), "-o", str(out), *args], capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(p.stderr)
    m = re.search(r"lightdepth: ([0-9.]+) s, (\d+)\.\.(\d+) samples per pixel(?: \(adaptive: mean ([0-9.]+)\))?", p.stderr)
    secs, lo, hi, mean = float(m.group(1)), int(m.group(2)), int(m.group(3)), m.group(4)
    return secs, float(mean) if mean else float(hi)


def relmse(ld, test, ref):
    p = subprocess.run([ld, "compare", str(test), str(ref)], capture_output=True, text=True)
    return float(re.search(r"relmse\s+([0-9.eE+-]+)", p.stdout + p.stderr).group(1))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene", nargs="?", default=str(ROOT / "scenes/default.toml"))
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--ref-spp", type=int, default=1024)
    ap.add_argument("--lightdepth", default=str(ROOT / "target/release/lightdepth"))
    ap.add_argument("--out", default=str(ROOT / "out/adaptive"))
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ref = out / f"{pathlib.Path(args.scene).stem}_reference_{args.ref_spp}.exr"
    if not ref.exists():
        print(f"rendering the reference ({args.ref_spp} spp, seed 99) ...", flush=True)
        render(args.lightdepth, args.scene, ref, ["--spp", str(args.ref_spp), "--seed", "99", "--noise-threshold", "0"])
    configs = [
        ("fixed 16 spp", ["--spp", "16", "--noise-threshold", "0"]),
        ("fixed 32 spp", ["--spp", "32", "--noise-threshold", "0"]),
        ("fixed 64 spp", ["--spp", "64", "--noise-threshold", "0"]),
        ("fixed 128 spp", ["--spp", "128", "--noise-threshold", "0"]),
        ("adaptive 0.02, 16..256", ["--spp", "256", "--noise-threshold", "0.02"]),
        ("adaptive 0.01, 16..256", ["--spp", "256", "--noise-threshold", "0.01"]),
        ("adaptive 0.005, 16..256", ["--spp", "256", "--noise-threshold", "0.005"]),
    ]
    times = {name: [] for name, _ in configs}
    result = {}
    for run in range(args.runs):
        for i, (name, extra) in enumerate(configs):
            img = out / f"config_{i}.exr"
            secs, mean_spp = render(args.lightdepth, args.scene, img, [*extra, "--passes", "beauty"])
            times[name].append(secs)
            if run == 0:
                result[name] = (mean_spp, relmse(args.lightdepth, img, ref))
    print(f"scene {pathlib.Path(args.scene).name}, reference {args.ref_spp} spp; median of {args.runs} interleaved runs")
    print(f"{'configuration':26} {'mean spp':>9} {'time (s)':>9} {'relMSE':>10} {'relMSE x time':>14}")
    for name, _ in configs:
        t = statistics.median(times[name])
        spp, e = result[name]
        print(f"{name:26} {spp:9.1f} {t:9.2f} {e:10.3e} {e * t:14.3e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
