"""Private: accept a TimeSeries or an ndarray (+ time or rate) and view it as (N, C) channels."""
from __future__ import annotations

from dataclasses import dataclass, replace
from math import prod

import numpy as np

from biodyn.errors import ConfigError, DataGapError, ShapeError
from biodyn.timeseries import TimeSeries, check_time

__all__ = ["SignalView", "as_signal_view", "rebuild"]


@dataclass(frozen=True)
class SignalView:
    """``values`` flattened to (N, C); ``entity[c]`` is the index on the second axis of channel c."""

    time: np.ndarray
    values: np.ndarray
    trailing: tuple
    entity_names: tuple
    template: TimeSeries | None

    @property
    def per_entity(self) -> int:
        return prod(self.trailing[1:]) if len(self.trailing) > 1 else 1

    def channel_name(self, c: int, /) -> str:
        name = self.entity_names[c // self.per_entity]
        if len(self.trailing) == 2 and self.trailing[1] in (2, 3):
            return f"{name} {'xyz'[c % self.per_entity]}"
        if self.per_entity > 1:
            return f"{name}[{c % self.per_entity}]"
        return name

    def require_finite(self, action: str, /) -> None:
        """Raise DataGapError naming the first NaN/Inf channel and frame (``action``: "cannot ...")."""
        bad = np.argwhere(~np.isfinite(self.values))
        if bad.size:
            row, ch = (int(v) for v in bad[0])
            raise DataGapError(f"{action}: {self.channel_name(ch)} is NaN at frame {row} "
                               f"(t = {self.time[row]:.4g} s); fill gaps first (biodyn.signal.fill_gaps) or trim "
                               "the trial")


def as_signal_view(ts, /, *, time=None, fs_hz: float | None = None, labels=None, what: str = "signal") -> SignalView:
    """View ``ts`` (TimeSeries, or (N, ...) ndarray with ``time`` or ``fs_hz``) as (N, C) channels."""
    if isinstance(ts, TimeSeries):
        t, v, names, template = ts.time, ts.values, ts.labels, ts
    else:
        v = np.asarray(ts, dtype=float)
        if v.ndim == 0:
            raise ShapeError(f"{what} must be an (N, ...) array with time first, found a scalar")
        if time is not None:
            t = check_time(time)
        elif fs_hz is not None:
            if not fs_hz > 0:
                raise ConfigError(f"fs_hz must be a positive sampling rate [Hz], found {fs_hz!r}")
            t = np.arange(v.shape[0]) / float(fs_hz)
        else:
            raise ConfigError(f"{what} given as an ndarray needs time=<(N,) seconds> or fs_hz=<rate in Hz>")
        names, template = labels, None
        if t.shape[0] != v.shape[0]:
            raise ShapeError(f"{what}: time has {t.shape[0]} samples but values have {v.shape[0]} (time first)")
    trailing = v.shape[1:]
    n_ent = trailing[0] if trailing else 1
    if not names:
        names = tuple(f"channel {i}" for i in range(n_ent))
    flat = v.reshape(v.shape[0], -1)
    return SignalView(time=t, values=flat, trailing=tuple(trailing), entity_names=tuple(names), template=template)


def rebuild(view: SignalView, values2d, /, *, time=None):
    """Reshape (M, C) channels back to the input's trailing shape, as a TimeSeries if the input was one."""
    v = np.asarray(values2d, dtype=float).reshape((values2d.shape[0], *view.trailing))
    if view.template is None:
        return v
    if time is None:
        return view.template.with_values(v)
    return replace(view.template, time=np.asarray(time, dtype=float), values=v)
