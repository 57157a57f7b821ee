"""Plausibility checks on the live data: do the channels agree with each other and the commands?

A limit check sees a value beyond a bound; it does not see a sensor that lies within its range.
These checks do, block by block, each with a bound and a time it must persist for (the rig
file's ``[plausibility]``; without the section the defaults of ``PlausibilityConfig``, and the
run's ``plausibility`` metadata says which):

``frozen``
    a channel reads the identical value for ``frozen_ms`` or longer while the setpoint moves
    (at rest a noise-free backend may legitimately read constants; a stuck sensor is harmless
    until the actuator moves, and found as soon as it does). A live sensor's noise (the
    rig file's ``noise_*`` against the ADC quantum) moves its reading nearly every sample: with
    the LVDT's 10 µm against its 3.8 µm quantum two consecutive readings agree with probability
    ≈ 0.15, 100 in a row (50 ms at 2 kHz) about 1e-82. A channel whose configured noise is below
    its quantum cannot be judged this way and is not checked; a reading at an end of the
    sensor's range is clipped, not frozen (the strut pressure reads 0 MPa gauge while the
    chamber cavitates in a fast rebound), and does not count.
``tracking``
    |setpoint − displacement| above ``tracking_error_mm`` for ``tracking_time_ms``: the actuator
    is not where it was sent (a ramp lags by v/K_v, 4.4 mm at 1.1 m/s and 40 Hz; a frozen or
    wrong LVDT, a stuck servo valve exceed it).
``current``
    |measured − commanded CVV current| above ``current_error_mA`` for ``current_time_ms`` (the
    coil's L/R lag brings a 1.5 A step within 50 mA in 3.4 τ, 47 ms at τ = 13.9 ms): an open
    coil, a driver fault. The command is the plan segment's current from its start, then each of
    its actions in turn, as the bench reports them.
``force_balance``
    |force − p_strut·A_piston| above ``force_balance_N`` for ``force_balance_time_ms``: the load
    cell and the strut pressure transducer measure the same thing (eq. 4.20: the strut force is
    the strut pressure on the piston plus seal friction, < 200 N), so one of them is wrong.

Each is a ``plausibility`` event naming the check, the sensor and since when (``since_ns``,
DAQ time), written once per episode. The ones that leave the run without a trustworthy
displacement, force or strut pressure (a frozen ``displacement``, ``force`` or ``p_strut``, a
tracking failure) are *unsafe* (severity ``error``): the runner aborts the run to the safe state
with the event's message as the reason. The others (current, force balance, a frozen
accumulator channel) are warnings: the run goes on, and the analysis finds them in the events.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from rigctl.recording.schema import PRESSURE_FIELDS
from rigctl.rig.base import RigEvent
from rigctl.rig.config import PlausibilityConfig, RigConfig

#: channels checked for freezing; a frozen one of the first three leaves the run unsafe
FROZEN_CHANNELS: tuple[str, ...] = ("displacement", "force", *PRESSURE_FIELDS)
UNSAFE_FROZEN = ("displacement", "force", "p_strut")

_UNITS = {"displacement": ("mm", 1e3), "force": ("N", 1.0)} | {
    name: ("MPa", 1e-6) for name in PRESSURE_FIELDS
}


@dataclass(frozen=True)
class Finding:
    """One implausibility, as the event it becomes."""

    check: str
    sensor: str
    since_ns: int
    daq_time_ns: int
    message: str
    unsafe: bool

    def event(self) -> dict[str, Any]:
        return {
            "daq_time_ns": self.daq_time_ns,
            "kind": "plausibility",
            "message": self.message,
            "severity": "error" if self.unsafe else "warning",
            "data": {
                "check": self.check,
                "sensor": self.sensor,
                "since_ns": self.since_ns,
                "unsafe": self.unsafe,
            },
        }


#: rows of the compiled scan after the frozen channels
_TRACK, _CURRENT, _BALANCE = 0, 1, 2


@njit(cache=True)
def _scan(
    t: np.ndarray,
    values: np.ndarray,  # (frozen channels, n)
    lo: np.ndarray,
    hi: np.ndarray,
    last: np.ndarray,  # (frozen channels + 1,), updated: last readings, last setpoint
    setpoint: np.ndarray,
    x: np.ndarray,
    current: np.ndarray,
    command: np.ndarray,
    force: np.ndarray,
    p_strut: np.ndarray,
    area: float,
    bounds: np.ndarray,  # tracking [m], current [A], force balance [N]
    hold_ns: np.ndarray,  # (rows,)
    since: np.ndarray,  # (rows,), updated
    active: np.ndarray,  # (rows,), updated
    reported: np.ndarray,  # (rows,), updated
    hit: np.ndarray,  # (rows, 3): since, at, sample index (-1: none)
) -> None:
    """One pass over a block: for every check, whether its condition holds at each sample and
    since when; the first sample at which it has held for its hold time (once per episode)."""
    n_f = values.shape[0]
    rows = n_f + 3
    for r in range(rows):
        hit[r, 0] = -1
        hit[r, 1] = -1
        hit[r, 2] = -1
    for i in range(t.size):
        # a channel can only be judged frozen while the actuator is being moved
        moving = setpoint[i] != last[n_f]
        last[n_f] = setpoint[i]
        for r in range(rows):
            if r < n_f:
                v = values[r, i]
                bad = moving and v == last[r] and lo[r] < v < hi[r]  # NaN is never equal
                last[r] = v
            elif r - n_f == _TRACK:
                bad = abs(setpoint[i] - x[i]) > bounds[_TRACK]
            elif r - n_f == _CURRENT:
                bad = abs(current[i] - command[i]) > bounds[_CURRENT]
            else:
                bad = abs(force[i] - p_strut[i] * area) > bounds[_BALANCE]
            if bad:
                if not active[r]:
                    active[r] = True
                    reported[r] = False
                    since[r] = t[i - 1] if (r < n_f and i > 0) else t[i]
                if not reported[r] and t[i] - since[r] >= hold_ns[r]:
                    reported[r] = True
                    if hit[r, 1] < 0:
                        hit[r, 0] = since[r]
                        hit[r, 1] = t[i]
                        hit[r, 2] = i
            else:
                active[r] = False
                reported[r] = False


class PlausibilityMonitor:
    """The live checks of one run (module docstring)."""

    def __init__(self, rig: RigConfig) -> None:
        cfg: PlausibilityConfig = rig.plausibility
        self.config = cfg
        self.area = rig.model.piston_area_m2
        self.frozen = [
            name
            for name in FROZEN_CHANNELS
            if rig.sensors[name].present
            and rig.sensors[name].noise_std >= rig.sensors[name].quantum
        ]
        sensors = [rig.sensors[name] for name in self.frozen]
        #: readings within a quantum of a range end are clipped, not frozen
        self._lo = np.array([c.range_min + c.quantum for c in sensors])
        self._hi = np.array([c.range_max - c.quantum for c in sensors])
        self._last = np.full(len(self.frozen) + 1, np.nan)
        rows = len(self.frozen) + 3
        holds = [cfg.frozen_s] * len(self.frozen) + [
            cfg.tracking_s,
            cfg.current_s,
            cfg.force_balance_s,
        ]
        self._hold_ns = np.array([round(h * 1e9) for h in holds], np.int64)
        self._bounds = np.array([cfg.tracking_error_m, cfg.current_error_A, cfg.force_balance_N])
        self._since = np.zeros(rows, np.int64)
        self._active = np.zeros(rows, np.bool_)
        self._reported = np.zeros(rows, np.bool_)
        self._hit = np.zeros((rows, 3), np.int64)
        #: the commanded CVV current, as the bench reports segments and actions
        self.command_A = 0.0
        self._actions: list[float] = []
        #: (DAQ time, current) of the command changes not yet applied to samples
        self._changes: list[tuple[int, float]] = []
        self._command_before = 0.0

    def metadata(self) -> dict[str, str]:
        c = self.config
        return {
            "source": c.source,
            "frozen_s": f"{c.frozen_s:g}",
            "tracking_error_m": f"{c.tracking_error_m:g}",
            "tracking_s": f"{c.tracking_s:g}",
            "current_error_A": f"{c.current_error_A:g}",
            "current_s": f"{c.current_s:g}",
            "force_balance_N": f"{c.force_balance_N:g}",
            "force_balance_s": f"{c.force_balance_s:g}",
            "frozen_checked": ",".join(self.frozen),
        }

    def observe(self, events: Iterable[RigEvent], segments: dict[int, Any]) -> None:
        """Follow the commanded current: a segment's own, then its actions in order."""
        for e in events:
            if e.kind == "segment_start":
                seg = segments.get(int(e.data.get("index", -1)))
                if seg is not None:
                    self.command_A = float(seg.segment.cvv_current_A)
                    self._actions = [float(a.cvv_current_A) for a in seg.segment.actions]
                    self._changes.append((int(e.daq_time_ns), self.command_A))
            elif e.kind == "state" and ("cvv_current_A" in e.data or "index_low" in e.data):
                if "cvv_current_A" in e.data:
                    self.command_A = float(e.data["cvv_current_A"])
                    if self._actions:
                        self._actions.pop(0)
                elif self._actions:
                    self.command_A = self._actions.pop(0)
                self._changes.append((int(e.daq_time_ns), self.command_A))

    def safe_state(self, daq_time_ns: int) -> None:
        """The bench was sent to its safe state: CVV 0 A from then on."""
        self.command_A = 0.0
        self._actions = []
        self._changes.append((int(daq_time_ns), 0.0))

    def check(self, block: np.ndarray) -> list[Finding]:
        """The new findings in ``block`` (earliest first)."""
        if block.size == 0:
            return []
        t = np.ascontiguousarray(block["daq_time_ns"], dtype=np.int64)
        n = t.size
        values = np.empty((len(self.frozen), n))
        for r, name in enumerate(self.frozen):
            values[r] = block[name]

        command = np.full(n, self._command_before)
        for t_change, value in sorted(self._changes):
            command[t >= t_change] = value
        self._changes.clear()
        self._command_before = float(command[-1])

        def col(name: str) -> np.ndarray:
            return np.ascontiguousarray(block[name], dtype=np.float64)

        _scan(
            t, values, self._lo, self._hi, self._last, col("setpoint"), col("displacement"),
            col("cvv_current"), command, col("force"), col("p_strut"), self.area,
            self._bounds, self._hold_ns, self._since, self._active, self._reported, self._hit,
        )  # fmt: skip
        out: list[Finding] = []
        c = self.config
        for row in np.flatnonzero(self._hit[:, 1] >= 0):
            r = int(row)
            since, at, i = (int(v) for v in self._hit[r])
            held = f"since {since * 1e-9:.3f} s"
            if r < len(self.frozen):
                name = self.frozen[r]
                unit, scale = _UNITS[name]
                out.append(
                    Finding(
                        "frozen", name, since, at,
                        f"{name} sensor frozen at {float(values[r, i]) * scale:.6g} {unit} "
                        f"{held} (no change for {(at - since) * 1e-6:.0f} ms)",
                        name in UNSAFE_FROZEN,
                    )
                )  # fmt: skip
                continue
            k = r - len(self.frozen)
            s = block[i]
            if k == _TRACK:
                err = float(s["setpoint"] - s["displacement"])
                out.append(
                    Finding(
                        "tracking", "displacement", since, at,
                        f"displacement does not follow the setpoint: {err * 1e3:+.1f} mm off "
                        f"(bound {c.tracking_error_m * 1e3:g} mm) {held}",
                        True,
                    )
                )  # fmt: skip
            elif k == _CURRENT:
                out.append(
                    Finding(
                        "current", "cvv_current", since, at,
                        f"CVV current {float(s['cvv_current']):.3f} A does not follow its "
                        f"command {float(command[i]):g} A (bound {c.current_error_A * 1e3:g} mA) "
                        f"{held}",
                        False,
                    )
                )  # fmt: skip
            else:
                imbalance = float(s["force"] - s["p_strut"] * self.area)
                out.append(
                    Finding(
                        "force_balance", "force,p_strut", since, at,
                        f"load cell and strut pressure disagree: force − p_strut·A = "
                        f"{imbalance:+.0f} N (bound {c.force_balance_N:g} N) {held}",
                        False,
                    )
                )  # fmt: skip
        out.sort(key=lambda f: f.daq_time_ns)
        return out
