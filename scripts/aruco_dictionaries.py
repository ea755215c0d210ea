"""Writes core/src/calib/aruco/dictionaries.rs: the bit tables of OpenCV's predefined
ArUco dictionaries, read from opencv-python (cv2.aruco.getPredefinedDictionary; the
tables are those of OpenCV's modules/objdetect/src/aruco/predefined_dictionaries.hpp,
Apache 2.0), each marker drawn by cv2.aruco.generateImageMarker and its inner bits
read back, so that the table is what OpenCV prints.

    python3 scripts/aruco_dictionaries.py core/src/calib/aruco/dictionaries.rs

A marker's code: its n × n inner cells row-major from the top-left, the first cell the
most significant bit, white 1. Needs opencv-python-headless and numpy.
"""
import sys

import cv2
import numpy as np

A = cv2.aruco

# (table, OpenCV's name of its largest dictionary, marker side in cells)
TABLES = [
    ("ARUCO_4X4", "DICT_4X4_1000", 4),
    ("ARUCO_5X5", "DICT_5X5_1000", 5),
    ("ARUCO_6X6", "DICT_6X6_1000", 6),
    ("ARUCO_7X7", "DICT_7X7_1000", 7),
    ("ARUCO_ORIGINAL", "DICT_ARUCO_ORIGINAL", 5),
]

# Every predefined dictionary: its name, table and marker count.
NAMED = [
    (f"DICT_{n}X{n}_{count}", f"ARUCO_{n}X{n}", count)
    for n in (4, 5, 6, 7)
    for count in (50, 100, 250, 1000)
] + [("DICT_ARUCO_ORIGINAL", "ARUCO_ORIGINAL", 1024)]


def codes(name, n):
    d = A.getPredefinedDictionary(getattr(A, name))
    out = []
    for i in range(d.bytesList.shape[0]):
        img = A.generateImageMarker(d, i, n + 2)
        bits = (img[1:-1, 1:-1] > 127).astype(int).ravel()
        code = 0
        for b in bits:
            code = (code << 1) | int(b)
        out.append(code)
    return d, out


def main():
    path = sys.argv[1]
    tables = {}
    lines = [
        "//! The bit tables of OpenCV's predefined ArUco dictionaries, written by",
        "//! `scripts/aruco_dictionaries.py` from opencv-python " + cv2.__version__ + " (OpenCV's",
        "//! `modules/objdetect/src/aruco/predefined_dictionaries.hpp`, Apache 2.0). A code: the",
        "//! marker's n × n inner cells row-major from the top-left, the first cell the most",
        "//! significant bit, white 1. Generated: do not edit.",
        "",
        "/// One of OpenCV's predefined dictionaries: the first `count` codes of `codes`.",
        "#[derive(Debug, Clone, Copy, PartialEq, Eq)]",
        "pub struct Predefined {",
        "    /// OpenCV's name, e.g. `DICT_4X4_50`.",
        "    pub name: &'static str,",
        "    /// Cells along a marker's side (inside its black border).",
        "    pub side: usize,",
        "    /// The codes, the marker with id k at k.",
        "    pub codes: &'static [u64],",
        "    /// How many of them the dictionary has.",
        "    pub count: usize,",
        "    /// Bits OpenCV corrects at most (`maxCorrectionBits`).",
        "    pub max_correction_bits: u32,",
        "}",
        "",
        "impl Predefined {",
        "    const fn new(",
        "        name: &'static str,",
        "        side: usize,",
        "        codes: &'static [u64],",
        "        count: usize,",
        "        max_correction_bits: u32,",
        "    ) -> Self {",
        "        Self {",
        "            name,",
        "            side,",
        "            codes,",
        "            count,",
        "            max_correction_bits,",
        "        }",
        "    }",
        "}",
        "",
    ]
    for table, name, n in TABLES:
        d, c = codes(name, n)
        tables[table] = (n, c)
        lines.append(f"/// The codes of `{name}` ({len(c)} markers of {n} × {n} cells).")
        lines.append("#[rustfmt::skip]")
        lines.append(f"const {table}: [u64; {len(c)}] = [")
        width = 2 + (n * n + 3) // 4
        per_line = max(1, 97 // (width + 2))
        for k in range(0, len(c), per_line):
            lines.append("    " + " ".join(f"0x{v:0{width - 2}x}," for v in c[k:k + per_line]))
        lines.append("];")
        lines.append("")
    lines.append("/// Every predefined dictionary, by OpenCV's name.")
    lines.append(f"pub const PREDEFINED: [Predefined; {len(NAMED)}] = [")
    for name, table, count in NAMED:
        d, c = codes(name, tables[table][0])
        assert c == tables[table][1][:count], name
        side = tables[table][0]
        lines.append(f"    Predefined::new(\"{name}\", {side}, &{table}, {count}, {d.maxCorrectionBits}),")
    lines.append("];")
    open(path, "w").write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
