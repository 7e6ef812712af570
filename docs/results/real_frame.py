"""A picture of infer's output on a real recording: every object pixel in its label's colour.

    python docs/results/real_frame.py REC.bag OUT.png [--model CKPT] [--frame 0] [--work DIR]

Runs ``afford-logs infer REC`` (the 19 default classes, or ``--model``), reads the
``/afford/frame`` + ``/afford/points`` of frame ``--frame`` back from the output, and draws
the depth image in grey (near is light) with each predicted point's depth pixel in the colour
of its label (the annotation colours of the Rerun view), a box and the dominant label at each
object, and a legend of the labels present with their share of the object points.
"""

from __future__ import annotations

import argparse
import itertools
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from afford_logs.evaluate_recording import read_predictions
from afford_logs.io.bags import open_recording
from afford_logs.labels import color_of

AFFORD = [sys.executable, "-m", "afford_logs.cli.main"]


def render(depth_m: np.ndarray, pred, scale: int = 1) -> Image.Image:
    """Return the RGB picture of one frame's predictions over its depth image (H, W)."""
    h, w = depth_m.shape
    valid = np.isfinite(depth_m) & (depth_m > 0)
    grey = np.zeros((h, w), np.float32)
    if valid.any():
        lo, hi = np.percentile(depth_m[valid], [2, 98])
        grey = np.where(valid, 1.0 - np.clip((depth_m - lo) / max(hi - lo, 1e-6), 0, 1), 0)
    rgb = np.repeat((40 + 150 * grey)[..., None], 3, axis=2).astype(np.uint8).reshape(-1, 3)
    palette = np.array([color_of(lab, i) for i, lab in enumerate(pred.labels)], np.uint8)
    rgb[pred.pixel_index] = palette[pred.affordance_ids]
    img = Image.fromarray(rgb.reshape(h, w, 3)).resize((w * scale, h * scale), Image.NEAREST)
    draw = ImageDraw.Draw(img)
    for obj in pred.objects:
        pix = pred.pixel_index[pred.object_ids == obj.id]
        if len(pix) == 0:
            continue
        ys, xs = np.divmod(pix, w)
        box = [xs.min() * scale, ys.min() * scale, xs.max() * scale, ys.max() * scale]
        draw.rectangle(box, outline=(255, 255, 255), width=2)
        draw.text((box[0] + 3, box[1] + 3), f"#{obj.id} {obj.dominant_label}", fill="white")
    counts = np.bincount(pred.affordance_ids, minlength=len(pred.labels))
    total = max(int(counts.sum()), 1)
    y = 6
    for k in np.argsort(-counts):
        if counts[k] == 0:
            break
        draw.rectangle([6, y, 18, y + 10], fill=tuple(int(c) for c in palette[k]))
        draw.text((24, y - 1), f"{pred.labels[k]} {100 * counts[k] / total:.0f}%", fill="white")
        y += 14
    return img


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recording", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--model", default=None, help="checkpoint (default: the shipped model)")
    ap.add_argument("--frame", type=int, default=0, help="index of the frame to draw")
    ap.add_argument("--scale", type=int, default=1)
    ap.add_argument("--work", type=Path, default=None, help="keep the infer output here")
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp())
    work.mkdir(parents=True, exist_ok=True)
    out_mcap = work / f"{args.recording.stem}-afford.mcap"
    model = ["--model", str(args.model)] if args.model else []
    subprocess.run(
        AFFORD + ["infer", str(args.recording), "-o", str(out_mcap), "--force", "--quiet", *model],
        check=True,
    )
    preds = read_predictions(out_mcap)
    with open_recording(out_mcap) as rec:
        frame = next(itertools.islice(rec.depth_frames(), args.frame, None), None)
    if frame is None:
        raise SystemExit(f"{args.recording} has no frame {args.frame}")
    pred = preds[frame.stamp_ns]
    render(frame.depth_m, pred, args.scale).save(args.out)
    found = ", ".join(f"#{o.id} {o.dominant_label}" for o in pred.objects)
    print(f"{args.out}: frame {args.frame}, {len(pred.objects)} objects ({found})")


if __name__ == "__main__":
    main()
