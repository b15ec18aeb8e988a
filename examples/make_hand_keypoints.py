"""Generate the hand_keypoints example: 2-D hand landmarks as MediaPipe writes them.

Writes, next to this script::

    hand_keypoints/hand.json    40 frames of 21 landmarks (normalised x, y; z = 0;
                                visibility), MediaPipe's order and format

The landmarks are the true keypoints of the simulated hand of the bundled sequence
(``artipose run``'s default input: ``finger-bend``, seed 0, whose phalanx lengths are in
its truth.json), projected orthographically, with uniform noise within ±1.5 px; in frames
10-12 the index tip has visibility 0.1 (an occlusion). Lift them with

    artipose lift examples/hand_keypoints/hand.json --skeleton hand --noise 1.5 \\
        --min-confidence 0.5 --out out/lift

Run it again (with artipose installed) to regenerate the file; the seed is fixed:

    python examples/make_hand_keypoints.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from artipose.handsim import load_truth
from artipose.pipeline import default_sequence

SEED = 5
NOISE = 1.5 - 0.001  # px, drawn in ±NOISE: within the --noise 1.5 bound


def main() -> None:
    truth = load_truth(default_sequence() / "truth.json")
    width, height = truth["image_size"]
    rng = np.random.default_rng(SEED)
    frames = []
    for fr in truth["frames"]:
        kp = np.asarray(fr["keypoints_2d"], float) + rng.uniform(-NOISE, NOISE, (21, 2))
        vis = np.full(21, 0.99)
        if 10 <= fr["index"] <= 12:
            vis[8] = 0.1  # index tip
        frames.append(
            {
                "frame": fr["index"],
                "landmarks": [
                    {"x": round(u / width, 6), "y": round(v / height, 6), "z": 0.0, "visibility": c}
                    for (u, v), c in zip(kp, vis, strict=True)
                ],
            }
        )
    out = Path(__file__).parent / "hand_keypoints" / "hand.json"
    out.parent.mkdir(exist_ok=True)
    doc = {"image_width": width, "image_height": height, "frames": frames}
    out.write_text(json.dumps(doc, separators=(",", ":")) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
