#!/usr/bin/env python3
"""Where a render's time goes: perf samples of `lightdepth render` by category.

    perf record -F 1000 --call-graph dwarf,16384 -o perf.data \
        target/release/lightdepth render scenes/default.toml -o /tmp/frame.exr -q
    perf script -i perf.data -F ip,sym > perf.txt
    python3 scripts/perf_categories.py perf.txt

Samples outside `render_row` count as outside the render loop, and samples whose innermost frame
is in libembree3 (unsymbolized) as Embree. Each other sample goes to the first category, in the
order of CATEGORIES below, whose patterns its stack matches (inlined frames included). BENCHMARKS.md lists the shares this gives.
"""
import collections
import sys

# (category, groups of substrings): a stack is in the category when, for some group, every
# substring of the group occurs somewhere in the stack's frames; the first matching category
# wins.
CATEGORIES = [
    ("E0 grid nodes, built on first use", [["IrradianceCache::node_value"]]),
    ("support-light tables, built on first use", [["support_lights::build"], ["OnceLock", "SupportLights"]]),
    ("support vertices: light sampling, E0 lookup, weights", [["Integrator::support"]]),
    ("next-event estimation at synthetic vertices", [["nee_sample"], ["LightDepthMap::sample"]]),
    ("MIS pdfs of BSDF rays", [["map_light_at"], ["pdf_"]]),
    ("the hidden-point test", [["hides"], ["map_cannot_see"]]),
    ("the map's view of hit points (direction -> pixel)", [["view_point"], ["dir_to_uv"]]),
    ("BSDF sampling and evaluation", [["Bsdf"]]),
    ("film", [["PixelSum"], ["film::"]]),
    ("camera rays", [["generate_pixel_ray"], ["camera::"]]),
    ("map radiance lookups", [["radiance"], ["bilinear"], ["captured"]]),
    ("our ray-engine wrapper", [["coherent"], ["EmbreeEngine"]]),
]


def strip_generics(frame: str) -> str:
    out, depth = [], 0
    for ch in frame.replace(" (inlined)", ""):
        if ch == "<":
            depth += 1
        elif ch == ">":
            depth = max(0, depth - 1)
        elif depth == 0:
            out.append(ch)
    return "".join(out)


def main() -> None:
    if len(sys.argv) != 2:
        sys.exit("usage: perf_categories.py PERF_SCRIPT_OUTPUT (from perf script -F ip,sym)")
    try:
        text = open(sys.argv[1], encoding="utf-8", errors="replace").read()
    except OSError as e:
        sys.exit(f"perf_categories.py: cannot read {sys.argv[1]}: {e}")
    counts, total = collections.Counter(), 0
    for block in text.split("\n\n"):
        frames = [line.strip().split(" ", 1)[1] for line in block.strip().split("\n") if " " in line.strip()]
        if not frames:
            continue
        total += 1
        names = [strip_generics(f) for f in frames]
        if not any("render_row" in n for n in names):
            counts["outside the render loop (set-up, writing the files)"] += 1
            continue
        leaf = frames[0]
        if leaf.startswith("0x") or leaf.startswith("rtc") or "[unknown]" in leaf:
            counts["Embree, inside its calls"] += 1
            continue
        joined = " | ".join(names)
        for name, groups in CATEGORIES:
            if any(all(p in joined for p in group) for group in groups):
                counts[name] += 1
                break
        else:
            counts["the rest of the path loop (inlined into render_row)"] += 1
    if total == 0:
        sys.exit(f"perf_categories.py: no samples in {sys.argv[1]}")
    print(f"{total} samples")
    for name, k in counts.most_common():
        print(f"{100 * k / total:6.2f}%  {name}")


if __name__ == "__main__":
    main()
