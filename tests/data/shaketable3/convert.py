"""Rewrite one run of the mini shake table's three-storey steel model (Xsens DOT
inertial sensors on the table and on each floor) as one CSV (README.md).

    python tests/data/shaketable3/convert.py RUN_FOLDER > tests/data/shaketable3/NAME.csv

RUN_FOLDER holds the run's four sensor files, one per floor, in folders named
``Ground Floor``, ``1st Floor``, ``2nd Floor`` and ``3rd Floor (Top floor)`` (the source
repository's layout), and the event's name as the files' prefix, e.g. ``(Northridge)``:
give it as the second argument. Each file: 7 header lines, the column names
(``PacketCounter,SampleTimeFine,Euler_X,…,Acc_X,Acc_Y,Acc_Z,…``), then one line a sample.
``SampleTimeFine`` is the sensors' common clock in µs (8333 µs a sample: 120 Hz).

The columns written: ``t_s``, the clock from the first kept sample in s (6 decimals, as
the clock gives them); then each sensor's ``Acc_X`` (m/s², the sensor's x axis, along
the table's motion on every floor: the floors' transfer functions from the table are
+1.0 below the first mode), less its mean over the first 5 s, while the table is still
(the sensors' offsets and the tilt's share of gravity). The first sample of each file
(all zeros, before the sensors report) is left out.
"""

import sys
from pathlib import Path

import numpy as np

FLOORS = {"table": "Ground Floor", "floor_1": "1st Floor", "floor_2": "2nd Floor",
          "floor_3": "3rd Floor (Top floor)"}
QUIET = 5.0          # s of still table at the start, for each sensor's offset


def read_xsens(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(clock in µs, Acc_X in m/s²) of one sensor file, without its first (empty) sample."""
    lines = path.read_text().splitlines()
    header = lines[7].split(",")
    table = np.loadtxt(lines[8:], delimiter=",", usecols=(header.index("SampleTimeFine"),
                                                          header.index("Acc_X")))
    return table[1:, 0], table[1:, 1]


def main(folder: str, event: str) -> None:
    clocks, cols = [], {}
    for name, sub in FLOORS.items():
        (path,) = sorted((Path(folder) / sub).glob(f"({event})*.csv"))
        clock, ax = read_xsens(path)
        clocks.append(clock)
        cols[name] = ax
    n = min(len(c) for c in clocks)
    for c in clocks:
        if not np.array_equal(c[:n], clocks[0][:n]):
            raise SystemExit("the sensors' clocks differ: not one synchronised run")
    t = (clocks[0][:n] - clocks[0][0]) * 1e-6
    quiet = t < QUIET
    out = sys.stdout
    out.write(f"# mini shake table, three-storey steel model, {event} on the table; Acc_X of "
              "each sensor less its still-table mean, m/s^2; see README.md\n")
    out.write(",".join(["t_s", *cols]) + "\n")
    data = {k: v[:n] - v[:n][quiet].mean() for k, v in cols.items()}
    for k in range(n):
        out.write(",".join([f"{t[k]:.6f}", *(f"{data[c][k]:.5f}" for c in cols)]) + "\n")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
