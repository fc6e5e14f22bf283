#!/usr/bin/env python3
"""Measured screen error against triangles and time: the adaptive mesh at
τ = 0.5, 1, 2, 4 and every uniform level, on the fitted view and a close-up,
for each volume; a Markdown table on stdout, the figures as JSON and a plot.

    python3 benches/error_curve.py TETRALOD_BINARY OUT_DIR [--volumes mni,ml] [--png PATH]

Each point is one `tetralod measure STORE --iso V [--pixel-error T | --level L]
--json` run: p99 of the per-pixel distance to the full-resolution surface
(`tetralod::image::screen_error`), the triangles, and the seconds from the
store in memory to the mesh (selection + extraction from scratch for the
adaptive mesh, decode + extraction for a uniform level). The close-up looks
at the fitted view's target from 30% of its distance. Needs matplotlib for
the PNG (Debian's python3-matplotlib).
"""
import argparse
import json
import os
import subprocess
import sys

TAUS = [0.5, 1.0, 2.0, 4.0]
VOLUMES = {
    # name: (how to make the store, isovalue)
    "mni": (["tests/data/mni152_t1_2009a_1mm.nii.gz"], 80.0),
    "ml": (["--synthetic", "marschner-lobb:256"], 0.5),
}


def run(binary, args):
    r = subprocess.run([binary, *map(str, args)], capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"tetralod {' '.join(map(str, args))}: {r.stderr.strip()}")
    return r.stdout


def measure(binary, store, iso, view, how):
    out = json.loads(run(binary, ["measure", store, "--iso", iso, *view, *how, "--json"]))
    s = out["seconds"]
    return {
        "p99_px": out["measured"]["p99_px"],
        "p50_px": out["measured"]["p50_px"],
        "one_sided": out["measured"]["one_sided_fraction"],
        "triangles": out["triangles"],
        "seconds": s["selection"] + s["extraction"],
        "camera": out["camera"],
    }


def close_up(camera, path):
    """The camera moved to 30% of its distance from the target."""
    eye = [t + 0.3 * (e - t) for e, t in zip(camera["eye"], camera["target"])]
    with open(path, "w") as f:
        json.dump({**camera, "eye": eye}, f)
    return ["--camera", path]


def curves(binary, out, name):
    source, iso = VOLUMES[name]
    store = os.path.join(out, f"{name}.tlod")
    if not os.path.exists(store):
        run(binary, ["encode", *source, "-o", store])
    info = run(binary, ["info", store])
    finest = 3 * int(info.split("octaves:")[1].split("K =")[1].split()[0])
    fitted = measure(binary, store, iso, ["--view", "iso"], ["--level", finest])
    views = {"fitted": ["--view", "iso"],
             "close-up": close_up(fitted["camera"], os.path.join(out, f"{name}-close.json"))}
    rows = []
    for view, flags in views.items():
        for tau in TAUS:
            m = measure(binary, store, iso, flags, ["--pixel-error", tau])
            rows.append({"volume": name, "view": view, "mesh": f"adaptive τ = {tau}", **m})
        for level in range(finest + 1):
            m = measure(binary, store, iso, flags, ["--level", level])
            if m["triangles"] == 0:
                continue
            rows.append({"volume": name, "view": view, "mesh": f"level {level}", **m})
        print(f"{name} {view}: {len(rows)} points", file=sys.stderr)
    return rows


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    volumes = sorted({r["volume"] for r in rows})
    fig, axes = plt.subplots(len(volumes), 2, figsize=(11, 4.2 * len(volumes)), squeeze=False)
    for i, name in enumerate(volumes):
        for j, (x, label) in enumerate([("triangles", "triangles"), ("seconds", "seconds")]):
            ax = axes[i][j]
            for view, colour in [("fitted", "tab:blue"), ("close-up", "tab:orange")]:
                for kind, marker, style in [("adaptive", "o", "-"), ("level", "s", ":")]:
                    # In the order of τ and of the levels (as measured).
                    pts = [(r[x], max(r["p99_px"], 1e-3)) for r in rows
                           if r["volume"] == name and r["view"] == view
                           and r["mesh"].startswith(kind)]
                    if pts:
                        ax.plot(*zip(*pts), style, marker=marker, color=colour,
                                label=f"{view}, {'adaptive τ' if kind == 'adaptive' else 'uniform levels'}")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel(label)
            ax.set_ylabel("measured p99 screen error (px; 0 drawn at 0.001)")
            ax.set_title(f"{name}: error against {label}")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("binary")
    p.add_argument("out")
    p.add_argument("--volumes", default="mni,ml")
    p.add_argument("--png", help="write the plot here (default OUT/error_curve.png)")
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    rows = [r for name in a.volumes.split(",") for r in curves(a.binary, a.out, name)]
    for r in rows:
        r.pop("camera")
    with open(os.path.join(a.out, "error_curve.json"), "w") as f:
        json.dump(rows, f, indent=1)
    print("| volume | view | mesh | triangles | seconds | p50 px | p99 px | one-sided |")
    print("|---|---|---|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['volume']} | {r['view']} | {r['mesh']} | {r['triangles']:,} | "
              f"{r['seconds']:.3f} | {r['p50_px']:.3f} | {r['p99_px']:.3f} | {r['one_sided']:.4f} |")
    plot(rows, a.png or os.path.join(a.out, "error_curve.png"))


if __name__ == "__main__":
    main()
