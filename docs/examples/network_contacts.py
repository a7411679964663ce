"""The contact statistics of a run over time, from its history.csv: the pairs in contact
(segment on segment, segment on sphere, sphere on sphere; each thread's ``contacts``
counts the pairs it is in, so the scene's pairs are half their sum) and the mean
coordination, the pairs per thread.

    python docs/examples/network_contacts.py out/network/stagnation_100 docs/network-contacts.png
"""
import csv
import sys
from collections import defaultdict
from pathlib import Path


def contact_series(run: Path):
    per_time = defaultdict(list)
    with open(run / "history.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            per_time[float(row["t"])].append(int(float(row["contacts"])))
    times = sorted(per_time)
    pairs = [0.5 * sum(per_time[t]) for t in times]
    coordination = [sum(per_time[t]) / len(per_time[t]) for t in times]
    touching = [sum(1 for c in per_time[t] if c > 0) / len(per_time[t]) for t in times]
    return times, pairs, coordination, touching


def main(run: str, png: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, pairs, coord, touching = contact_series(Path(run))
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.4), constrained_layout=True)
    ax[0].plot([x * 1e3 for x in t], pairs, color="C0")
    ax[0].set_xlabel("t (ms)")
    ax[0].set_ylabel("pairs in contact")
    ax[1].plot([x * 1e3 for x in t], coord, color="C1", label="contacts per thread")
    ax[1].plot([x * 1e3 for x in t], touching, color="C2", label="fraction of threads touching")
    ax[1].set_xlabel("t (ms)")
    ax[1].legend(frameon=False)
    fig.suptitle(f"{Path(run).name}: contacts over time")
    fig.savefig(png, dpi=120)
    print(png, f"(most pairs at once: {max(pairs):.0f}, at t = {t[pairs.index(max(pairs))]:.4f} s)")


if __name__ == "__main__":
    main(*sys.argv[1:3])
