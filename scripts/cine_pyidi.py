"""Phantom CINE: Oscilens' packed 10-bit codes against pyIDI (cine-reader).

Unpacks every image of the shared data_small_cine.cine as four 10-bit codes in five
bytes (most significant bits first, rows top-down — what core/src/video/cine.rs does),
prints the code sums that core/tests/video_files.rs asserts, and checks that the codes
put through cine-reader's Vision Research 10→12-bit table equal pyIDI's frames exactly.

    pip install pyidi cine-handler numpy
    python3 scripts/cine_pyidi.py ../shared/data/pyidi/data_small_cine.cine
"""
import struct
import sys

import numpy as np
import pyidi
from cine_reader._lookup import LOOKUP_TABLE

path = sys.argv[1] if len(sys.argv) > 1 else "../shared/data/pyidi/data_small_cine.cine"
with open(path, "rb") as f:
    raw = f.read()
count = struct.unpack_from("<I", raw, 20)[0]
off_bmp, off_offsets = struct.unpack_from("<I", raw, 24)[0], struct.unpack_from("<I", raw, 32)[0]
width, height = struct.unpack_from("<ii", raw, off_bmp + 4)
size = width * height * 10 // 8
offsets = struct.unpack_from(f"<{count}q", raw, off_offsets)
codes = []
for at in offsets:
    skip = struct.unpack_from("<I", raw, at)[0]
    b = np.frombuffer(raw, np.uint8, size, at + skip).astype(np.uint64).reshape(-1, 5)
    word = (b[:, 0] << 32) | (b[:, 1] << 24) | (b[:, 2] << 16) | (b[:, 3] << 8) | b[:, 4]
    px = np.stack([(word >> s) & 0x3FF for s in (30, 20, 10, 0)], axis=1).reshape(height, width)
    codes.append(px.astype(np.int64))
codes = np.array(codes)
print(f"{len(codes)} images {width}x{abs(height)}; code sums: frame 0 {codes[0].sum()}, "
      f"frame {len(codes) - 1} {codes[-1].sum()}, all {codes.sum()}; min {codes.min()} max {codes.max()}")
frames = pyidi.VideoReader(path).get_frames()
same = np.array_equal(LOOKUP_TABLE[codes], frames)
print(f"pyIDI {pyidi.__version__}: {frames.shape}, codes through the lookup table "
      f"{'equal pyIDI exactly' if same else 'DIFFER from pyIDI'}")
sys.exit(0 if same else 1)
