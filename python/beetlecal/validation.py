"""How well a calibration does on data it was not fitted to: :func:`validate` gives the residual
|A| - g of every static interval of a second recording, or of each interval of the fitting
recording predicted by a fit without it (leave-one-interval-out), their RMS, and the intervals
that disagree far beyond the scatter."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from .calibrate import FLAG_SIGMAS, AccelCalibration, calibrate_accelerometer
from .logs import LogData, StaticIntervals, detect_static
from .model import residuals

__all__ = ["ValidationReport", "validate"]


@dataclass(frozen=True)
class ValidationReport:
    """What :func:`validate` found.

    Attributes
    ----------
    method : "second recording" or "leave-one-interval-out".
    residuals : (k,) |A_i| - g of each static interval's mean, m/s^2.
    rms : RMS of ``residuals``, m/s^2.
    fit_rms : RMS of the calibration's own residuals (on the data it was fitted to), m/s^2.
    flagged : indices of intervals beyond 3.5 robust standard deviations (MAD) of the residuals.
    intervals : the StaticIntervals validated on.

    Examples
    --------
    >>> import beetlecal as bc
    >>> log = bc.simulate_log(seed=0)
    >>> cal = bc.calibrate_from_log(log.samples, log.rate_hz, model=9, seed=0)
    >>> bc.validate(cal, loo=True).method
    'leave-one-interval-out'
    """

    method: str
    residuals: NDArray[np.float64]
    rms: float
    fit_rms: float
    flagged: tuple[int, ...]
    intervals: StaticIntervals

    def table(self) -> str:
        """One line per interval: index, start, stop, samples, residual (m/s^2), flag."""
        lines = [f"{'#':>4} {'start':>9} {'stop':>9} {'samples':>8} {'|A|-g (m/s^2)':>14}"]
        for i, (a, b, e) in enumerate(zip(self.intervals.start, self.intervals.stop, self.residuals, strict=False)):
            mark = "  flagged" if i in self.flagged else ""
            lines.append(f"{i:>4} {a:>9} {b:>9} {b - a:>8} {e:>14.4g}{mark}")
        return "\n".join(lines)

    def __str__(self) -> str:
        if self.fit_rms > 0:
            against = f"{self.rms / self.fit_rms:.3g}x the fit's own {self.fit_rms:.4g} m/s^2"
        else:  # a fit through every interval it was given: its own residual is no yardstick
            against = "the fit's own residual is 0 (it passes through every interval it was fitted to)"
        head = (
            f"validation ({self.method}): {len(self.residuals)} intervals, residual RMS {self.rms:.4g} m/s^2, "
            f"{against}; flagged {list(self.flagged)}"
        )
        return head + "\n" + self.table()

    def plot(self, ax: Any = None) -> Any:
        """The residual of each interval (flagged ones in red) on a matplotlib axis."""
        from .plot import _plt

        plt = _plt()
        ax = ax if ax is not None else plt.subplots()[1]
        idx = np.arange(len(self.residuals))
        ax.bar(idx, self.residuals, color=["tab:red" if i in self.flagged else "tab:blue" for i in idx])
        ax.set_xlabel("static interval")
        ax.set_ylabel("|A| - g (m/s^2)")
        ax.set_title(f"{self.method}: RMS {self.rms:.3g} m/s^2")
        return ax


def _flagged(e: NDArray[np.float64]) -> tuple[int, ...]:
    robust = 1.4826 * float(np.median(np.abs(e - np.median(e))))
    return tuple(int(i) for i in np.flatnonzero(np.abs(e) > FLAG_SIGMAS * robust)) if robust > 0 else ()


def _leave_one_out(cal: AccelCalibration, means: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.empty(means.shape[0])
    for i in range(means.shape[0]):
        rest = np.delete(means, i, axis=0)
        fit = calibrate_accelerometer(
            rest,
            g=cal.g,
            preset=cal.params,
            fix=list(cal.held),
            gauge=cast(Any, cal.gauge),
            loss=cast(Any, cal.loss),
            seed=i,
        )
        out[i] = residuals(fit.params, means[i : i + 1], cal.g)[0]
    return out


def validate(
    cal: AccelCalibration,
    log: Any = None,
    *,
    rate_hz: float | None = None,
    loo: bool = False,
    detect: dict[str, Any] | None = None,
) -> ValidationReport:
    """Validate ``cal`` on ``log`` (a LogData, array or DataFrame; its static intervals are found
    with ``detect``'s options), or by leave-one-interval-out when ``loo`` is true (on ``log``'s
    intervals, or on the calibration's own when ``log`` is None: each interval's residual comes
    from a fit to the others, with the calibration's model, gauge and loss).

    Examples
    --------
    >>> import beetlecal as bc
    >>> log = bc.simulate_log(seed=0)
    >>> cal = bc.calibrate_from_log(log.samples, log.rate_hz, model=9, seed=0)
    >>> report = bc.validate(cal, loo=True)
    >>> bool(report.rms < 0.05)
    True
    """
    if not isinstance(cal, AccelCalibration):
        raise TypeError(f"cal: got {type(cal).__name__}, expected an AccelCalibration")
    if log is None:
        iv = cal.intervals
        if not isinstance(iv, StaticIntervals):
            raise ValueError("log: got None, expected a recording (this calibration carries no interval means)")
        loo = True
    else:
        if rate_hz is None and isinstance(log, LogData):
            rate_hz = log.rate_hz
        iv = detect_static(log, rate_hz, **(detect or {}))
    if len(iv) == 0:
        raise ValueError("log: no static intervals found, expected a recording with still holds")
    if loo:
        if len(iv) <= cal.free_coordinates:
            raise ValueError(
                f"log: got {len(iv)} static intervals for {cal.free_coordinates} free parameters, expected more "
                "intervals than parameters: leaving one out must leave enough to refit (validate on a second "
                "recording instead)"
            )
        e = _leave_one_out(cal, iv.means)
    else:
        cal.apply(iv.means)  # the unit and magnitude checks
        e = residuals(cal.params, iv.means, cal.g)
    fit_rms = float(np.sqrt(np.mean(cal.residuals**2)))
    return ValidationReport(
        method="leave-one-interval-out" if loo else "second recording",
        residuals=e,
        rms=float(np.sqrt(np.mean(e**2))),
        fit_rms=fit_rms,
        flagged=_flagged(e),
        intervals=iv,
    )
