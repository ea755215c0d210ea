#!/usr/bin/env python3
"""Two cameras' sound with three hand claps, encoded by ffmpeg as real camera files
are: cam_a.mp4 and cam_b.mov in core/tests/data/audio (AAC-LC, 48 kHz, mono, beside
a small H.264 video track). Camera B started recording 7.3 ms after camera A, so each
clap comes 7.3 ms earlier in its file (offset −7.3 ms in core::sync's convention).
The claps (bursts of band-limited noise, 0.3 ms rise, 6 ms decay, delayed by
windowed-sinc interpolation) are drawn here with Python's own
random module, each camera hearing them through a different one-pole low-pass and
gain over its own background noise — nothing from Oscilens. Needs ffmpeg on PATH.
"""
import math
import pathlib
import random
import struct
import subprocess
import tempfile
import wave

RATE = 48000
SECONDS = 3.0
CLAPS_S = [0.8, 1.35, 2.1]
DIR = pathlib.Path(__file__).resolve().parent.parent / "core/tests/data/audio"


def clap_shape(seed):
    """One draw per sample: a band-limited sound, delayed by windowed-sinc interpolation."""
    rng = random.Random(seed)
    return [
        min(k / RATE / 0.3e-3, 1.0) * math.exp(-k / RATE / 6e-3) * rng.gauss(0, 1) / 3
        for k in range(int(0.06 * RATE))
    ]


def sinc(v):
    return 1.0 if abs(v) < 1e-12 else math.sin(math.pi * v) / (math.pi * v)


def band_limited(x, u, lobes=16):
    i = math.floor(u)
    return sum(x[m] * sinc(u - m) * sinc((u - m) / lobes)
               for m in range(i - lobes + 1, i + lobes + 1) if 0 <= m < len(x))


def camera(start_s, gain, corner_hz, noise, seed, shape):
    n = int(SECONDS * RATE)
    x = [0.0] * n
    for c in CLAPS_S:
        local = c - start_s
        for k in range(max(0, int(local * RATE) - 16), min(n, int((local + 0.06) * RATE) + 16)):
            x[k] += gain * band_limited(shape, (k / RATE - local) * RATE)
    a = math.exp(-2 * math.pi * corner_hz / RATE)
    rng = random.Random(seed)
    y, s = [], 0.0
    for v in x:
        s = a * s + (1 - a) * v
        y.append(max(-1.0, min(1.0, s + rng.gauss(0, noise))))
    return y


def encode(samples, out):
    with tempfile.TemporaryDirectory() as tmp:
        wav = pathlib.Path(tmp) / "sound.wav"
        with wave.open(str(wav), "wb") as w:
            w.setnchannels(1)
            w.setsampwidth(2)
            w.setframerate(RATE)
            w.writeframes(b"".join(struct.pack("<h", round(v * 32767)) for v in samples))
        subprocess.check_call([
            "ffmpeg", "-v", "error", "-y", "-f", "lavfi", "-i",
            f"testsrc2=size=64x48:rate=30", "-i", str(wav), "-t", str(SECONDS),
            "-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "40",
            "-c:a", "aac", "-b:a", "64k", "-ar", str(RATE), "-ac", "1", str(out)])


shape = clap_shape(2026)
DIR.mkdir(parents=True, exist_ok=True)
encode(camera(0.0, 0.8, 6000.0, 0.002, 1, shape), DIR / "cam_a.mp4")
encode(camera(0.0073, 0.5, 3500.0, 0.003, 2, shape), DIR / "cam_b.mov")
