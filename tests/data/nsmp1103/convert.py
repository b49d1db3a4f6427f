"""Rewrite the USGS NSMP record of station 1103 (Berkeley; Great Western Savings building),
event nc72948801 (M4.4, 2018-01-04 10:39 UTC, 2 km from the building), as one CSV.

    python tests/data/nsmp1103/convert.py SMC_FOLDER > tests/data/nsmp1103/berkeley-2018.csv

SMC_FOLDER holds the `1103.HN2.NP.*_a.smc` files (corrected accelerograms, cm/s², 200
samples per second, one clock). Their layout: 11 text lines; 48 integers in 6 lines (the
14th: the component's azimuth, the 16th: the number of comment lines, the 17th: the number
of samples); 50 reals in 10 lines (the 2nd: samples per second); the comment lines; then
the samples, 8 to a line, 10 characters each.

The columns keep each sensor's own azimuth (`BE_351` is the basement's east side, pointing
351°); the derived columns are along 171°, the horizontal the upper floors' sensors point:
`base_171` = −(BE_351 + BW_351)/2, `floor4_171` = (4E_171 + 4W_171)/2 (the mean of the two
cores cancels the floor's twist), `roof_171` = RC_171 (the roof's centre).
"""

import sys
from pathlib import Path

import numpy as np

CHANNELS = ("BE", "BW", "4E", "4W", "RC")


def read_smc(path: Path) -> tuple[float, int, np.ndarray]:
    """(samples per second, azimuth in degrees, samples) of one SMC file."""
    lines = path.read_text().splitlines()
    ints = [int(v) for v in " ".join(lines[11:17]).split()]
    reals = [float(lines[17 + i][15 * j:15 * (j + 1)]) for i in range(10) for j in range(5)]
    n_comment, n = ints[15], ints[16]
    values = [float(line[10 * j:10 * (j + 1)]) for line in lines[27 + n_comment:]
              for j in range(len(line) // 10)]
    if len(values) != n:
        raise SystemExit(f"{path}: {len(values)} samples, the header says {n}")
    return reals[1], ints[13], np.array(values)


def main(folder: str) -> None:
    cols, rates = {}, set()
    for ch in CHANNELS:
        rate, azimuth, a = read_smc(Path(folder) / f"1103.HN2.NP.{ch}_a.smc")
        rates.add(rate)
        cols[f"{ch}_{azimuth}"] = a
    if len(rates) != 1:
        raise SystemExit(f"the channels' rates differ: {sorted(rates)}")
    fs = rates.pop()
    cols["base_171"] = -(cols["BE_351"] + cols["BW_351"]) / 2
    cols["floor4_171"] = (cols["4E_171"] + cols["4W_171"]) / 2
    cols["roof_171"] = cols["RC_171"]
    n = len(cols["BE_351"])
    out = sys.stdout
    out.write("# USGS NSMP station 1103, Berkeley; Great Western Savings building; event "
              "nc72948801 (M4.4, 2018-01-04). Accelerations in cm/s^2; see README.md\n")
    out.write(",".join(["t_s", *cols]) + "\n")
    for k in range(n):
        out.write(",".join([f"{k / fs:.3f}", *(f"{cols[c][k]:.5g}" for c in cols)]) + "\n")


if __name__ == "__main__":
    main(sys.argv[1])
