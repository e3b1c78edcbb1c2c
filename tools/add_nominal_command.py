"""Add the ``nominal_command`` column to a learned.npz made before the column existed.

Usage::

    python tools/add_nominal_command.py examples/learned.npz

Re-runs the file's nominal run (the deterministic policy from offset 0, lock-stepped DART:
``hoapstack.learning.evaluate.nominal_run``), checks that it is the run the file recorded
(CoM, measured joints, targets, within 1e-9), and writes the commands of each tick into
the file with ``hoapstack.learning.export.set_optional``: atomically, every other array
byte for byte as it was. It then reads both versions back and says which arrays are bit-identical.
A file whose recorded run does not match the re-run is refused (nothing written).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from hoapstack.exceptions import HoapError
from hoapstack.learning.evaluate import nominal_run
from hoapstack.learning.export import load_learned, set_optional

RECORDED = {"nominal_com": "com", "nominal_q": "q", "nominal_q_target": "q_target"}
TOLERANCE = 1e-9  # the behaviour reference's: the same run, up to round-off of the libraries


def _arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__.strip().splitlines()[0], "\nusage: add_nominal_command.py FILE",
              file=sys.stderr)
        return 2
    path = Path(argv[0])
    try:
        load_learned(path)
    except HoapError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    before = _arrays(path)
    print(f"re-running the nominal run of {path} (lock-stepped DART) ...", flush=True)
    ep, commands = nominal_run(path)
    trace = ep.info["trace"]
    for key, name in RECORDED.items():
        diff = float(np.abs(np.asarray(trace[name]) - before[key]).max())
        print(f"  {key}: re-run differs by at most {diff:.3g}")
        if not diff <= TOLERANCE:
            print(f"error: {path}: the re-run is not the recorded run ({key} differs by "
                  f"{diff:.3g}); nothing written", file=sys.stderr)
            return 1
    print(f"  momentum {ep.momentum:.12g} kg m/s, {np.count_nonzero(commands)} ticks "
          f"commanded, |v| <= {np.abs(commands).max():.4f} m/s")
    set_optional(path, "nominal_command", commands)
    after = _arrays(path)
    same = [k for k in before if after[k].dtype == before[k].dtype
            and after[k].shape == before[k].shape and after[k].tobytes() == before[k].tobytes()]
    changed = sorted(set(before) - set(same))
    print(f"wrote {path}: nominal_command ({len(commands)},) added; {len(same)} of "
          f"{len(before)} arrays bit-identical" + (f", CHANGED: {changed}" if changed else ""))
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
