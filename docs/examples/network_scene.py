"""Write scenarios/network/stagnation_100.toml: 100 skeins released close together at a
corner of the steady cellular flow, where it is a planar extension of rate U k = 63 1/s.

A 10 x 10 lattice of skeins 150 um apart (each jittered by up to 30 um, its thread
pointing in a random direction), centred on the corner: the extension's compressing axis
brings the skeins and their threads together within a few hundredths of a second, and
its stretching axis unravels them along one line, where they touch, pile up and slide
along each other (contact on, as for every scene of several threads).

    python docs/examples/network_scene.py        # deterministic (seed 7)
"""
from pathlib import Path

import numpy as np

HEAD = '''name = "network_stagnation_100"
description = "100 skeins (R0 = 30 um, case C's peel law) released on a 10 x 10 lattice 150 um apart at a corner of the steady cellular flow (U = 1 m/s, 5 cm cells: there a planar extension of U k = 63 1/s), with steric contact: the compressing axis brings skeins and threads together, the stretching axis unravels them along one line, where they touch and pile up. Local drag. Written by docs/examples/network_scene.py (seed 7)."
model = "filament"
[fluid]
viscosity = 1.0e-3
[flow]
kind = "cellular"
speed = 1.0
wavenumber = 62.83185307179586
[thread]
radius = 1.0e-6
length = 3.0e-5
bending_modulus = 5.0e-18
shape = "straight"
[tail]
kind = "free"
[head]
kind = "skein"
radius = 30e-6
pinned = false
peel = {{ force_ratio = 10.0, exponent = 0.5, drag = "skein", velocity_scale = 1.0e-3 }}
[run]
t_end = 0.1
stop = "t_end"
[numerics]
nodes = 16
dt = 5.0e-5
[output]
dir = "out/network/stagnation_100"
every = 2.0e-3
history_every = 1.0e-3
'''


def main(path=Path(__file__).resolve().parents[2] / "scenarios" / "network" / "stagnation_100.toml"):
    rng = np.random.default_rng(7)
    text = HEAD.format()
    spacing, jitter = 150e-6, 30e-6
    k = 0
    for i in range(10):
        for j in range(10):
            x = (i - 4.5) * spacing + rng.uniform(-jitter, jitter)
            y = (j - 4.5) * spacing + rng.uniform(-jitter, jitter)
            angle = rng.uniform(0.0, 2.0 * np.pi)
            text += (f'[[threads]]\nname = "s{k:03d}"\n'
                     f'thread = {{ head_at = [{float(x)!r}, {float(y)!r}, 0.0], angle = {float(angle)!r} }}\n')
            k += 1
    path.write_text(text)
    print(path)


if __name__ == "__main__":
    main()
