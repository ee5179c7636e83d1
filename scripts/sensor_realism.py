"""How realistic are the simulated sensor's holes? Real Kinect frames vs the simulator.

For every frame, the hole fraction (pixels without depth) is measured as a function of the
incidence angle θ and of the distance. A hole has no depth and no normal of its own, so both
come from the surrounding valid depth: holes are filled with the nearest valid depth, and
normals are estimated on the filled map with a wide PCA window (``--window``). The same
procedure runs on the real frames in ``../shared/data/rgbd`` (NYU raw, TUM, SUN; docs/method.md, Data)
and on the simulated raw depth of synthetic scenes, so both sides share its biases; for the
simulation the curve from the true geometry is shown as well.

It also counts hole runs whose width matches a projector shadow, f·b·(1/z_near − 1/z_far),
by the side of the foreground object they lie on (which side the projector is on).

Writes ``OUT/sensor_realism.png`` and ``OUT/sensor_realism.md``; prints the table.

    python scripts/sensor_realism.py --scenes 12 --out realism-output
    python scripts/sensor_realism.py --sensor grazing_mid_deg=72,dark_return_prob=0.2
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import ndimage
from tqdm import tqdm

from geosparse import Intrinsics, estimate_normals
from geosparse.io import atomic_write, load_depth
from geosparse.options import parse_spec
from geosparse.scenes import StructuredLightSensor, generate_scene
from geosparse.viz import new_figure, save_figure

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rgbd"

#: (folder, depth PNG units per metre, intrinsics preset) — docs/method.md, Data
REAL_FRAMES = [("nyu_raw", 1000.0, "nyu-depth"), ("tum", 5000.0, "tum"), ("sun", 1000.0, "primesense")]

ANGLE_EDGES = np.arange(0, 91, 10)
DISTANCE_EDGES = np.array([0.0, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0, 8.0, 12.0])


@dataclass
class HoleCounts:
    """Holes and pixels per angle bin and per distance bin (summed over frames)."""

    angle_holes: np.ndarray = field(default_factory=lambda: np.zeros(len(ANGLE_EDGES) - 1))
    angle_pixels: np.ndarray = field(default_factory=lambda: np.zeros(len(ANGLE_EDGES) - 1))
    distance_holes: np.ndarray = field(default_factory=lambda: np.zeros(len(DISTANCE_EDGES) - 1))
    distance_pixels: np.ndarray = field(default_factory=lambda: np.zeros(len(DISTANCE_EDGES) - 1))
    holes: float = 0.0
    pixels: float = 0.0
    shadow_runs_left: int = 0
    shadow_runs_right: int = 0
    #: per frame: median |nᵀv| of window-5 PCA normals on valid pixels (how rough the depth is)
    view_cosines: list = field(default_factory=list)

    def add(self, holes: np.ndarray, theta_deg: np.ndarray, distance: np.ndarray, keep: np.ndarray) -> None:
        """Count (H, W) bool ``holes`` by θ (degrees) and distance (m) over pixels in ``keep``."""
        h, t, d = holes[keep], theta_deg[keep], distance[keep]
        a = np.clip(np.digitize(t, ANGLE_EDGES) - 1, 0, len(ANGLE_EDGES) - 2)
        b = np.clip(np.digitize(d, DISTANCE_EDGES) - 1, 0, len(DISTANCE_EDGES) - 2)
        self.angle_holes += np.bincount(a, weights=h, minlength=len(ANGLE_EDGES) - 1)
        self.angle_pixels += np.bincount(a, minlength=len(ANGLE_EDGES) - 1)
        self.distance_holes += np.bincount(b, weights=h, minlength=len(DISTANCE_EDGES) - 1)
        self.distance_pixels += np.bincount(b, minlength=len(DISTANCE_EDGES) - 1)
        self.holes += float(h.sum())
        self.pixels += float(h.size)

    @property
    def angle_fraction(self) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.angle_holes / self.angle_pixels

    @property
    def distance_fraction(self) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.distance_holes / self.distance_pixels


def fill_nearest(depth: np.ndarray) -> np.ndarray:
    """(H, W) float32: every hole takes the depth of the nearest valid pixel."""
    holes = depth <= 0
    if not holes.any():
        return depth
    _, (rows, cols) = ndimage.distance_transform_edt(holes, return_indices=True)
    return depth[rows, cols]


def incidence_from_depth(
    depth: np.ndarray, intrinsics: Intrinsics, window: int
) -> tuple[np.ndarray, np.ndarray]:
    """θ in degrees and distance in metres of every pixel, holes included (from filled depth)."""
    filled = fill_nearest(depth)
    normals = estimate_normals(filled, intrinsics, window=window)
    theta = np.degrees(np.arccos(np.clip(normals.view_cosine(), 0.0, 1.0)))
    return np.where(normals.valid, theta, np.nan), filled


def true_incidence(scene) -> np.ndarray:
    q = scene.pixel_q().reshape(*scene.shape, 2)
    rays = np.concatenate([q, np.ones((*scene.shape, 1))], axis=-1)
    cos = np.abs(np.einsum("hwc,hwc->hw", scene.normals, rays)) / np.linalg.norm(rays, axis=-1)
    return np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))


def median_view_cosine(depth: np.ndarray, intrinsics: Intrinsics, margin: int) -> float:
    """Median |nᵀv| of the geometry sampler's default normals (window 5) on valid pixels:
    noisy, rough depth gives random normals and low values."""
    normals = estimate_normals(depth, intrinsics, window=5)
    keep = normals.valid & _inner(depth.shape, margin)
    return float(np.median(normals.view_cosine()[keep]))


def count_shadow_runs(depth: np.ndarray, fb_px_m: float, margin: int) -> tuple[int, int]:
    """Row-wise hole runs between a near and a far surface whose width is that of a projector
    shadow (within a factor 2); returns (runs left of a foreground object, runs right of one)."""
    left = right = 0
    h, w = depth.shape
    for row in depth[margin : h - margin]:
        valid = row > 0
        change = np.flatnonzero(np.diff(valid.astype(np.int8)))
        starts, ends = change[valid[change]] + 1, change[~valid[change]] + 1
        for start in starts:
            after = ends[ends > start]
            if start < margin or not after.size or after[0] >= w - margin:
                continue
            end = after[0]
            z_left, z_right = row[start - 1], row[end]
            near, far = min(z_left, z_right), max(z_left, z_right)
            if far - near < 0.15:
                continue
            expected = fb_px_m * (1 / near - 1 / far)
            if 0.5 * expected <= end - start <= 2 * expected + 2:
                if z_right < z_left:
                    left += 1  # the hole lies left of the (nearer) object on its right
                else:
                    right += 1
    return left, right


def measure_real(data: Path, window: int, margin: int) -> dict[str, HoleCounts]:
    results = {}
    for folder, units, preset in REAL_FRAMES:
        path = data / folder / "depth.png"
        if not path.exists():
            print(f"skipping {folder}: {path} not found", file=sys.stderr)
            continue
        depth = load_depth(path, scale=units)
        intr = Intrinsics.preset(preset)
        theta, distance = incidence_from_depth(depth, intr, window)
        counts = HoleCounts()
        counts.add(depth == 0, theta, distance, _inner(depth.shape, margin) & np.isfinite(theta))
        counts.shadow_runs_left, counts.shadow_runs_right = count_shadow_runs(depth, 580.0 * 0.075, margin)
        counts.view_cosines.append(median_view_cosine(depth, intr, margin))
        results[folder] = counts
    return results


def measure_simulated(sensor: StructuredLightSensor, scenes: int, seed: int, size, window: int, margin: int):
    estimated, truth = HoleCounts(), HoleCounts()
    sim_s, scene_s = [], []
    for i in tqdm(range(scenes), desc="simulated scenes", unit="scene"):
        t0 = time.perf_counter()
        scene = generate_scene(seed + i, width=size[0], height=size[1])
        t1 = time.perf_counter()
        raw = sensor.simulate(scene, np.random.default_rng([seed, i]))
        t2 = time.perf_counter()
        scene_s.append(t1 - t0)
        sim_s.append(t2 - t1)
        theta, distance = incidence_from_depth(raw, scene.intrinsics, window)
        inner = _inner(raw.shape, margin)
        estimated.add(raw == 0, theta, distance, inner & np.isfinite(theta))
        truth.add(raw == 0, true_incidence(scene), scene.depth, inner)
        fb = sensor.focal_px * sensor.baseline_m * scene.intrinsics.fx / sensor.focal_px
        left, right = count_shadow_runs(raw, fb, margin)
        for counts in (estimated, truth):
            counts.shadow_runs_left += left
            counts.shadow_runs_right += right
        estimated.view_cosines.append(median_view_cosine(raw, scene.intrinsics, margin))
        truth.view_cosines.append(median_view_cosine(scene.depth, scene.intrinsics, margin))
    return estimated, truth, np.median(scene_s), np.median(sim_s)


def _inner(shape, margin: int) -> np.ndarray:
    keep = np.zeros(shape, dtype=bool)
    keep[margin : shape[0] - margin, margin : shape[1] - margin] = True
    return keep


def pooled(results: dict[str, HoleCounts]) -> HoleCounts:
    total = HoleCounts()
    for c in results.values():
        for name in ("angle_holes", "angle_pixels", "distance_holes", "distance_pixels"):
            setattr(total, name, getattr(total, name) + getattr(c, name))
        total.holes += c.holes
        total.pixels += c.pixels
        total.shadow_runs_left += c.shadow_runs_left
        total.shadow_runs_right += c.shadow_runs_right
        total.view_cosines += c.view_cosines
    return total


def table(columns: dict[str, HoleCounts]) -> str:
    names = list(columns)
    head = "| bin | " + " | ".join(names) + " |\n|---|" + "---|" * len(names) + "\n"
    lines = ["**Hole fraction vs incidence angle θ** (pixel share of the bin in brackets)\n", head]
    for k in range(len(ANGLE_EDGES) - 1):
        cells = [
            _cell(c.angle_fraction[k], c.angle_pixels[k], c.angle_pixels.sum()) for c in columns.values()
        ]
        lines.append(f"| {ANGLE_EDGES[k]}–{ANGLE_EDGES[k + 1]}° | " + " | ".join(cells) + " |\n")
    lines += ["\n**Hole fraction vs distance** (m)\n", head]
    for k in range(len(DISTANCE_EDGES) - 1):
        cells = [
            _cell(c.distance_fraction[k], c.distance_pixels[k], c.distance_pixels.sum())
            for c in columns.values()
        ]
        lines.append(f"| {DISTANCE_EDGES[k]:g}–{DISTANCE_EDGES[k + 1]:g} | " + " | ".join(cells) + " |\n")
    overall = [f"{c.holes / max(c.pixels, 1):.3f}" for c in columns.values()]
    lines.append("| **all** | " + " | ".join(overall) + " |\n")
    shadows = [f"{c.shadow_runs_left} / {c.shadow_runs_right}" for c in columns.values()]
    lines.append("| shadow-width runs left / right of objects | " + " | ".join(shadows) + " |\n")
    cosines = [f"{np.median(c.view_cosines):.2f}" if c.view_cosines else "–" for c in columns.values()]
    lines.append("| median cos θ of window-5 normals (valid pixels) | " + " | ".join(cosines) + " |\n")
    return "".join(lines)


def _cell(fraction: float, pixels: float, total: float) -> str:
    if pixels < 200:
        return "–"
    return f"{fraction:.3f} ({100 * pixels / total:.0f}%)"


def plot(real: dict[str, HoleCounts], real_all: HoleCounts, est: HoleCounts, truth: HoleCounts, path: Path):
    fig = new_figure(11.0, 4.2)
    for col, (edges, attr, xlabel) in enumerate(
        ((ANGLE_EDGES, "angle", "incidence angle θ [deg]"), (DISTANCE_EDGES, "distance", "distance [m]"))
    ):
        ax = fig.add_subplot(1, 2, col + 1)
        centres = 0.5 * (edges[1:] + edges[:-1])
        for name, c in real.items():
            ax.plot(centres, _masked_fraction(c, attr), lw=1, alpha=0.6, marker=".", label=f"real {name}")
        ax.plot(
            centres, _masked_fraction(real_all, attr), color="black", lw=2.5, marker="o", label="real, pooled"
        )
        ax.plot(
            centres,
            _masked_fraction(est, attr),
            color="tab:red",
            lw=2.5,
            marker="s",
            label="simulated (same estimate)",
        )
        ax.plot(
            centres,
            _masked_fraction(truth, attr),
            color="tab:red",
            lw=1.5,
            ls="--",
            label="simulated (true geometry)",
        )
        ax.set_xlabel(xlabel)
        ax.set_ylabel("hole fraction")
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
        if col == 0:
            ax.legend(fontsize=8, loc="upper left")
    fig.suptitle("Kinect v1 holes: real frames vs StructuredLightSensor on synthetic scenes")
    return save_figure(fig, path)


def _masked_fraction(c: HoleCounts, attr: str) -> np.ndarray:
    pixels = getattr(c, f"{attr}_pixels")
    return np.where(pixels >= 200, getattr(c, f"{attr}_fraction"), np.nan)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data", type=Path, default=DATA, help="folder with nyu_raw/, tum/, sun/ (docs/method.md, Data)"
    )
    parser.add_argument("--scenes", type=int, default=12, help="synthetic scenes to simulate")
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--size", default="640x480", help="synthetic frame size WxH")
    parser.add_argument("--window", type=int, default=15, help="PCA window for normals around holes")
    parser.add_argument("--margin", type=int, default=16, help="image border (pixels) left out of the counts")
    parser.add_argument(
        "--sensor", default="", help="sensor parameters as key=value,... (StructuredLightSensor)"
    )
    parser.add_argument("--out", type=Path, default=Path("realism-output"))
    args = parser.parse_args(argv)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    options = parse_spec(f"sensor:{args.sensor}")[1] if args.sensor else {}
    sensor = StructuredLightSensor.from_options(**options)

    real = measure_real(args.data, args.window, args.margin)
    if not real:
        print(f"no real frames under {args.data}; nothing to compare with", file=sys.stderr)
        return 1
    real_all = pooled(real)
    est, truth, scene_s, sim_s = measure_simulated(
        sensor, args.scenes, args.seed, size, args.window, args.margin
    )
    columns = {
        **{f"real {k}": v for k, v in real.items()},
        "real pooled": real_all,
        "sim (estimated θ)": est,
        "sim (true θ, z)": truth,
    }
    text = table(columns)
    timing = (
        f"\nmedian time per {size[0]}x{size[1]} frame: scene generation {scene_s * 1000:.0f} ms, "
        f"sensor simulation {sim_s * 1000:.0f} ms ({args.scenes} scenes)\n"
    )
    params = f"\nsensor: {sensor}\n"
    print(text + timing + params)
    args.out.mkdir(parents=True, exist_ok=True)
    with atomic_write(args.out / "sensor_realism.md", suffix=".md") as tmp:
        Path(tmp).write_text(text + timing + params)
    png = plot(real, real_all, est, truth, args.out / "sensor_realism.png")
    print(f"wrote {png} and {args.out / 'sensor_realism.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
