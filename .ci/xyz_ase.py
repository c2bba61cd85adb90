"""Reads a nerve-terminal trajectory with ASE, as a user would, and checks what it holds.

Usage: python .ci/xyz_ase.py FILE FRAMES ATOMS RADII
(RADII: the comma-separated radii the scene's species have.) Exits non-zero, saying why,
if ASE cannot read the file, or the frame count, the atom count, the radii or the cell
disagree with what the run was asked to write.
"""

import sys

import ase.io
import numpy as np


def main() -> int:
    path, frames, atoms, radii = sys.argv[1:5]
    want_radii = {float(r) for r in radii.split(",")}
    read = ase.io.read(path, index=":")
    problems = []
    if len(read) != int(frames):
        problems.append(f"{len(read)} frames, not {frames}")
    for k, a in enumerate(read):
        if len(a) != int(atoms):
            problems.append(f"frame {k}: {len(a)} atoms, not {atoms}")
        got = set(np.unique(a.arrays["radius"]).tolist())
        if got != want_radii:
            problems.append(f"frame {k}: radii {sorted(got)}, not {sorted(want_radii)}")
        frac = a.cell.scaled_positions(a.positions)
        outside = int(np.sum(np.any((frac < 0.0) | (frac > 1.0), axis=1)))
        if outside:
            problems.append(f"frame {k}: {outside} positions outside the cell")
    for p in problems:
        print(f"{path}: {p}", file=sys.stderr)
    if not problems:
        print(f"{path}: ASE reads {len(read)} frames of {atoms} particles, all in the cell")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
