"""The constellation propagated one satellite at a time with hapsira (the comparison baseline
of ``studies/benchmark_simulate.py``; runs in hapsira's own environment, not dyncrb's).

hapsira (the maintained fork of poliastro) has no vectorised propagator: each satellite is an
``Orbit`` propagated by ``CowellPropagator`` (DOP853, relative tolerance 1e-11, as dyncrb's
default) under two-body + J2 with the same GM, J2 and equatorial radius as dyncrb
(:mod:`dyncrb.constants`), sampled at the same epochs.  The script reads the initial states and
the epochs from a ``dyncrb simulate`` ``.npz`` output, writes the positions and velocities
(uncompressed ``.npz``, as dyncrb does) and prints the largest position difference to dyncrb's
trajectory, so the two runs are checked to compute the same thing.

Run (in hapsira's environment)::

    python3 -m venv results/venv-hapsira
    results/venv-hapsira/bin/pip install hapsira
    results/venv-hapsira/bin/python studies/hapsira_constellation.py DYNCRB.npz OUT.npz
"""

from __future__ import annotations

import sys
import time

import numpy as np
from astropy import units as u
from hapsira.bodies import Earth
from hapsira.core.perturbations import J2_perturbation
from hapsira.core.propagation import func_twobody
from hapsira.twobody import Orbit
from hapsira.twobody.propagation import CowellPropagator

# dyncrb.constants, in km (hapsira's core works in km and km/s)
GM_KM3_S2 = 3.986004418e5
J2 = 1.08262668e-3
R_EQ_KM = 6378.137


def accel(t0: float, state: np.ndarray, k: float) -> np.ndarray:
    """Two-body + J2 right-hand side (km, s)."""
    du = func_twobody(t0, state, k)
    ax, ay, az = J2_perturbation(t0, state, k, J2=J2, R=R_EQ_KM)
    du[3:] += np.array([ax, ay, az])
    return du


def main(argv: list[str]) -> int:
    src, out = argv
    d = np.load(src)
    t = d["t_s"]
    data = d["data"]  # (epochs, satellites, columns): x, y, z [km], vx, vy, vz [km/s], ...
    n = data.shape[1]
    propagator = CowellPropagator(rtol=1e-11, f=accel)
    tofs = (t - t[0]) << u.s
    rr = np.empty((len(t), n, 3))
    vv = np.empty((len(t), n, 3))
    start = time.perf_counter()
    for i in range(n):
        orbit = Orbit.from_vectors(Earth, data[0, i, 0:3] << u.km, data[0, i, 3:6] << u.km / u.s)
        r, v = propagator.propagate_many(orbit._state, tofs)
        rr[:, i] = r.to_value(u.km)
        vv[:, i] = v.to_value(u.km / u.s)
    elapsed = time.perf_counter() - start
    np.savez(out, t_s=t, r_km=rr, v_km_s=vv)
    diff_m = 1e3 * float(np.max(np.linalg.norm(rr - data[:, :, 0:3], axis=-1)))
    print(f"hapsira: {n} satellites x {len(t)} epochs propagated in {elapsed:.1f} s; "
          f"largest position difference to dyncrb {diff_m:.3g} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
