"""The container for propagated states."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dyncrb._typing import FloatArray


@dataclass(frozen=True, slots=True)
class Trajectory:
    """States of every satellite at every epoch, in the propagation frame.

    Parameters
    ----------
    t_s : ndarray, shape (n_times,)
        Seconds since the scenario epoch.
    r_m : ndarray, shape (n_times, n_sats, 3)
        Positions [m].
    v_m_s : ndarray, shape (n_times, n_sats, 3)
        Velocities [m/s].
    stm : ndarray, shape (n_times, n_sats, 6, 6), optional
        State-transition matrices ``d x(t) / d x(0)`` (only when requested).
    """

    t_s: FloatArray
    r_m: FloatArray
    v_m_s: FloatArray
    stm: FloatArray | None = None

    @property
    def n_times(self) -> int:
        """Number of epochs."""
        return self.t_s.shape[0]

    @property
    def n_sats(self) -> int:
        """Number of satellites."""
        return self.r_m.shape[1]

    def states(self) -> FloatArray:
        """Stacked states ``[r, v]``, shape (n_times, n_sats, 6) [m, m/s]."""
        return np.concatenate([self.r_m, self.v_m_s], axis=-1)


__all__ = ["Trajectory"]
