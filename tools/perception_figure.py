"""Draw docs/perception.png: KITTI frames with their labelled boxes, the registered clusters, and a bird's-eye view.

Per frame, two panels: the camera image with each labelled 2D box (the box a detector
would report) and the points of the cluster registration chose for it, projected and
coloured by depth; and a bird's-eye view of the cloud with the labelled 3D footprints and
the registered positions (a cross: a cluster; a circle: the pinhole fallback).

Usage::

    python tools/perception_figure.py [--data DIR] [--frames 000000 000002 000003] [--out docs/perception.png]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from g2nav_safe.config import RegistrationSettings
from g2nav_safe.perception.datasets import LabelledObject, Sample, load_kitti
from g2nav_safe.perception.registration import Registrar, Registration
from g2nav_safe.perception.types import Detection

#: classes drawn (DontCare has no 3D box)
DRAWN = ("Pedestrian", "Cyclist", "Car", "Van", "Truck", "Misc", "Person_sitting", "Tram")
COLOURS = {"Pedestrian": "tab:red", "Cyclist": "tab:orange", "Car": "tab:blue", "Van": "tab:cyan",
           "Truck": "tab:purple", "Misc": "tab:olive"}


def _register(sample: Sample) -> list[tuple[LabelledObject, Registration]]:
    objects = [o for o in sample.objects if o.kind in DRAWN and o.box_xyxy is not None]
    registrar = Registrar(sample.camera, dataclasses.replace(RegistrationSettings(), ground_z_m=sample.ground_z_m))
    regs = registrar.register(sample.points_xyz, [Detection(o.box_xyxy, o.label) for o in objects])
    return list(zip(objects, regs, strict=True))


def _footprint(obj: LabelledObject) -> np.ndarray:
    length, width = obj.size_lwh[0], obj.size_lwh[1]
    corners = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1], [1, 1]]) * [length / 2, width / 2]
    c, s = math.cos(obj.yaw_rad), math.sin(obj.yaw_rad)
    return corners @ np.array([[c, s], [-s, c]]) + obj.centre_xyz[:2]


def draw_frame(ax_img, ax_bev, sample: Sample) -> list[str]:
    """Draw one frame; returns a line per object (label, range, error)."""
    from matplotlib.patches import Rectangle

    pairs = _register(sample)
    ax_img.imshow(sample.image())
    lines = []
    for obj, reg in pairs:
        colour = COLOURS.get(obj.kind, "white")
        x0, y0, x1, y1 = obj.box_xyxy
        ax_img.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec=colour, lw=1.5))
        obs = reg.observation
        if obs is not None and len(obs.point_indices):
            uv, depth = sample.camera.project(sample.points_xyz[obs.point_indices])
            ax_img.scatter(uv[:, 0], uv[:, 1], c=depth, cmap="plasma", s=3, vmin=5, vmax=40, lw=0)
        err = math.nan if obs is None else float(np.linalg.norm(obs.position - obj.centre_xyz[:2]))
        rng = float(np.hypot(*obj.centre_xyz[:2]))
        ax_img.text(x0, y0 - 3, f"{obj.kind}: {err:.2f} m off", color=colour, fontsize=7, va="bottom",
                    bbox={"fc": "white", "ec": "none", "alpha": 0.8, "pad": 1})
        lines.append(f"{sample.name} {obj.kind:<10} {rng:5.1f} m  error {err:.2f} m"
                     f"{' (pinhole fallback)' if reg.fallback else ''}")
    ax_img.set_axis_off()
    ax_img.set_title(f"KITTI {sample.name}: labelled boxes, the registered clusters' points (colour: depth 5-40 m)",
                     fontsize=9)

    pts = sample.points_xyz
    above = pts[:, 2] > sample.ground_z_m + 0.15
    far = max([8.0] + [float(np.hypot(*o.centre_xyz[:2])) + 4.0 for o, _ in pairs])
    view = above & (pts[:, 0] > -2.0) & (pts[:, 0] < far) & (np.abs(pts[:, 1]) < far * 0.6)
    ax_bev.scatter(pts[view, 1], pts[view, 0], s=0.3, c="0.6", lw=0)
    for obj, reg in pairs:
        colour = COLOURS.get(obj.kind, "black")
        fp = _footprint(obj)
        ax_bev.plot(fp[:, 1], fp[:, 0], color=colour, lw=1.2)
        ax_bev.plot(obj.centre_xyz[1], obj.centre_xyz[0], "o", ms=3, color=colour)
        obs = reg.observation
        if obs is not None:
            if len(obs.point_indices):
                cl = pts[obs.point_indices]
                ax_bev.scatter(cl[:, 1], cl[:, 0], s=1.5, color=colour, lw=0)
            ax_bev.plot(obs.position[1], obs.position[0], "o" if reg.fallback else "x", ms=7, mew=2,
                        color="black", mfc="none")
    ax_bev.plot(0, 0, "k^", ms=6)
    ax_bev.set_xlim(far * 0.6, -far * 0.6)  # the Velodyne's y is left: left on the page
    ax_bev.set_ylim(-2.0, far)
    ax_bev.set_aspect("equal")
    ax_bev.set_xlabel("y [m] (left)", fontsize=8)
    ax_bev.set_ylabel("x [m] (forward)", fontsize=8)
    ax_bev.tick_params(labelsize=7)
    ax_bev.set_title("bird's eye: label footprint and centre (dot),\nregistered position (x; o: pinhole)",
                     fontsize=8)
    return lines


def main(argv: list[str] | None = None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default=str(Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
                                         / "kitti_sample"), help="the KITTI folder")
    p.add_argument("--frames", nargs="+", default=["000000", "000002", "000003"], help="frame ids")
    p.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "perception.png"))
    args = p.parse_args(argv)
    samples = list(load_kitti(args.data, args.frames))
    fig, axes = plt.subplots(len(samples), 2, figsize=(13, 3.1 * len(samples)),
                             gridspec_kw={"width_ratios": [3.3, 1]}, squeeze=False)
    for (ax_img, ax_bev), sample in zip(axes, samples, strict=True):
        for line in draw_frame(ax_img, ax_bev, sample):
            print(line)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
