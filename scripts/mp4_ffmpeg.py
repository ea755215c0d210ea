#!/usr/bin/env python3
"""Reference luma of the test MP4 files, decoded by ffmpeg (H.264 decoding is exact, so
every decoder must give the same samples). Writes core/tests/data/mp4/reference.csv:
per frame (presentation order) its time (s), the sum and the FNV-1a 64 hash of its
w·h luma bytes; and frame 2 of high_bframes.mp4
(a B-frame) whole as high_bframes_frame2.y. Needs ffmpeg and ffprobe on PATH.

The files themselves were made by ffmpeg 5.1.9 with libx264 (core 164), see
core/tests/data/mp4/SOURCE.txt."""
import json
import pathlib
import subprocess

DIR = pathlib.Path(__file__).resolve().parent.parent / "core/tests/data/mp4"


def fnv1a64(data: bytes) -> int:
    h = 0xCBF29CE484222325
    for b in data:
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


rows = ["file,frame,time_s,luma_sum,luma_fnv1a64"]
for path in sorted(DIR.glob("*.mp4")):
    probe = json.loads(subprocess.check_output([
        "ffprobe", "-v", "error", "-select_streams", "v:0", "-show_streams",
        "-show_frames", "-of", "json", str(path)]))
    stream = probe["streams"][0]
    w, h, fmt = stream["width"], stream["height"], stream["pix_fmt"]
    raw = subprocess.check_output([
        "ffmpeg", "-v", "error", "-i", str(path), "-f", "rawvideo", "-pix_fmt", fmt, "-"])
    frame_bytes = w * h * 3 // 2
    times = [float(f["pts_time"]) for f in probe["frames"]]
    assert len(raw) == frame_bytes * len(times), (len(raw), len(times))
    for i, t in enumerate(times):
        y = raw[i * frame_bytes: i * frame_bytes + w * h]
        rows.append(f"{path.name},{i},{t:.6f},{sum(y)},{fnv1a64(y):016x}")
        if path.name == "high_bframes.mp4" and i == 2:
            # The B-frame OpenH264 deblocks differently (cisco/openh264#3269), whole.
            (DIR / "high_bframes_frame2.y").write_bytes(y)
(DIR / "reference.csv").write_text("\n".join(rows) + "\n")
print("\n".join(rows[:3]), "…", len(rows) - 1, "frames")
