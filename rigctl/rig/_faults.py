"""Faults the simulated bench can be told to suffer, and the ``--fault SPEC`` grammar.

Grammar (one fault per ``--fault`` option, repeat the option for several)::

    SPEC   := KIND [ ":" PARAM { "," PARAM } ]
    PARAM  := KEY "=" VALUE            keys carry their unit, as in every file rigctl reads

    gas-leak:acc=1,rate_pct_s=0.5[,at_s=0]
        the floating-piston seal of accumulator 1 or 2 leaks (thesis 4.4: the 0.16 l one did):
        its gas mass falls by rate_pct_s percent of the mass it had when the leak began, per
        second of DAQ time (applied once per block), until the accumulator is empty
    dropout:channel=p_strut[,at_s=0][,duration_s=inf]
        a sensor stops answering: the channel reads NaN and the dropout flag is set
    stuck:channel=force[,at_s=0][,duration_s=inf]
        a sensor freezes at the value it read when the fault began; the stuck flag is set
    over-pressure:peak_MPa=40[,at_s=0][,rise_s=0.02][,duration_s=0.1]
        a strut-pressure excursion (a blocked passage): the strut pressure ramps to peak_MPa over
        rise_s, stays for duration_s and falls back over rise_s; the load cell sees it too
    lost-samples:fraction=0.01[,at_s=0][,duration_s=inf]
        that fraction of the samples is never delivered: a gap in seq and a gap event, never
        an invented value
    stall[:at_s=0]
        the bench stops delivering telemetry altogether (a lost link)
    coil-open[:at_s=0][,duration_s=inf]
        the CVV coil's circuit breaks: no current flows (the monitor reads 0 A and noise), the
        valve closes behind its spool lag (0 A is the hardest damping)
    drift:channel=force,rate_pct_min=1[,at_s=0]
        a sensor's zero drifts (temperature, a bridge going bad): its reading moves by
        rate_pct_min percent of the sensor's range per minute from at_s on, before the ADC
    spikes:channel=force,rate_per_s=2,amplitude_pct=5[,at_s=0][,duration_s=inf]
        electromagnetic interference (a contactor, the hydraulic pump's motor): single-sample
        spikes at random instants (Poisson, rate_per_s on average) of amplitude_pct percent of
        the sensor's range with random sign, before the ADC (a spike can clip at the range)

Times are seconds of DAQ time since the bench was armed. Channels are the sample fields of the
sensors: displacement, force, p_strut, p_acc1_oil, p_acc1_gas, p_acc2_oil, p_acc2_gas.

An injected fault is something a real bench would not know about itself, so it is reported as a
``fault`` event with severity ``warning`` when it begins (``data["injected"] = True``); what the
bench *does* notice (a limit tripped by the excursion, telemetry that stops) follows from the
physics and from the host's own checks.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

from rigctl.errors import ConfigError

#: the sensor channels a dropout or stuck fault can name (sample field names)
SENSOR_CHANNELS: tuple[str, ...] = (
    "displacement",
    "force",
    "p_strut",
    "p_acc1_oil",
    "p_acc1_gas",
    "p_acc2_oil",
    "p_acc2_gas",
)

#: kind -> {key: (required, default, minimum, maximum)}; channel/acc are handled apart
_NUMERIC: dict[str, dict[str, tuple[bool, float, float, float]]] = {
    "gas-leak": {
        "acc": (True, 0.0, 1.0, 2.0),
        "rate_pct_s": (True, 0.0, 0.0, 100.0),
        "at_s": (False, 0.0, 0.0, math.inf),
    },
    "dropout": {
        "at_s": (False, 0.0, 0.0, math.inf),
        "duration_s": (False, math.inf, 0.0, math.inf),
    },
    "stuck": {
        "at_s": (False, 0.0, 0.0, math.inf),
        "duration_s": (False, math.inf, 0.0, math.inf),
    },
    "over-pressure": {
        "peak_MPa": (True, 0.0, 0.0, 100.0),
        "at_s": (False, 0.0, 0.0, math.inf),
        "rise_s": (False, 0.02, 1e-4, 10.0),
        "duration_s": (False, 0.1, 0.0, math.inf),
    },
    "lost-samples": {
        "fraction": (True, 0.0, 0.0, 1.0),
        "at_s": (False, 0.0, 0.0, math.inf),
        "duration_s": (False, math.inf, 0.0, math.inf),
    },
    "stall": {"at_s": (False, 0.0, 0.0, math.inf)},
    "coil-open": {
        "at_s": (False, 0.0, 0.0, math.inf),
        "duration_s": (False, math.inf, 0.0, math.inf),
    },
    "drift": {
        "rate_pct_min": (True, 0.0, -100.0, 100.0),
        "at_s": (False, 0.0, 0.0, math.inf),
    },
    "spikes": {
        "rate_per_s": (True, 0.0, 0.0, 1000.0),
        "amplitude_pct": (True, 0.0, 0.0, 100.0),
        "at_s": (False, 0.0, 0.0, math.inf),
        "duration_s": (False, math.inf, 0.0, math.inf),
    },
}
_CHANNEL_KINDS = ("dropout", "stuck", "drift", "spikes")

FAULT_KINDS: tuple[str, ...] = tuple(_NUMERIC)

GRAMMAR_HELP = (
    "KIND[:KEY=VALUE,...], times in s of DAQ time since arming. "
    "gas-leak:acc=1|2,rate_pct_s=R[,at_s=T] (gas mass falls R % of the charge per s); "
    "dropout:channel=C[,at_s=T][,duration_s=D] (NaN + flag); "
    "stuck:channel=C[,at_s=T][,duration_s=D] (frozen value + flag); "
    "over-pressure:peak_MPa=P[,at_s=T][,rise_s=0.02][,duration_s=0.1] (strut pressure excursion); "
    "lost-samples:fraction=F[,at_s=T][,duration_s=D] (samples never delivered: seq gaps); "
    "stall[:at_s=T] (telemetry stops); "
    "coil-open[:at_s=T][,duration_s=D] (no CVV coil current); "
    "drift:channel=C,rate_pct_min=R[,at_s=T] (zero drifts R % of range per min); "
    "spikes:channel=C,rate_per_s=N,amplitude_pct=A[,at_s=T][,duration_s=D] (EMI spikes). "
    "Channels: " + ", ".join(SENSOR_CHANNELS) + "."
)


@dataclass(frozen=True)
class Fault:
    """One injected fault (SI units)."""

    kind: str
    spec: str
    at_s: float = 0.0
    duration_s: float = math.inf
    channel: str = ""
    acc: int = 0
    rate_per_s: float = 0.0  # gas-leak: fraction of the mass at the leak start, per second
    peak_Pa: float = 0.0  # over-pressure
    rise_s: float = 0.0
    fraction: float = 0.0  # lost-samples
    #: drift: fraction of the sensor's range per second; spikes: mean spikes per second
    drift_per_s: float = 0.0
    spikes_per_s: float = 0.0
    #: spikes: amplitude as a fraction of the sensor's range
    amplitude: float = 0.0
    extra: dict[str, float] = field(default_factory=dict, compare=False)

    @property
    def end_s(self) -> float:
        if self.kind == "over-pressure":
            return self.at_s + 2.0 * self.rise_s + self.duration_s
        return self.at_s + self.duration_s

    def describe(self) -> str:
        return {
            "gas-leak": f"gas leak in accumulator {self.acc}: "
            f"{self.rate_per_s * 100:g} % of its gas mass per s",
            "dropout": f"sensor dropout on {self.channel}",
            "stuck": f"stuck sensor on {self.channel}",
            "over-pressure": f"strut over-pressure excursion to {self.peak_Pa / 1e6:g} MPa",
            "lost-samples": f"{self.fraction * 100:g} % of samples lost",
            "stall": "telemetry stalled",
            "coil-open": "CVV coil open circuit",
            "drift": f"zero drift on {self.channel}: "
            f"{self.drift_per_s * 6000:g} % of its range per min",
            "spikes": f"EMI spikes on {self.channel}: {self.spikes_per_s:g}/s of "
            f"{self.amplitude * 100:g} % of its range",
        }[self.kind]


def _fail(spec: str, message: str, value: object = None, allowed: str | None = None) -> ConfigError:
    return ConfigError(
        message, field="--fault", value=spec if value is None else value, allowed=allowed
    )


def parse_fault(spec: str) -> Fault:
    """Parse one ``--fault`` SPEC (see the module docstring); ``ConfigError`` if it is bad."""
    text = spec.strip()
    kind, _, rest = text.partition(":")
    kind = kind.strip().lower()
    if kind not in _NUMERIC:
        raise _fail(spec, f"unknown fault kind {kind!r}", allowed=" | ".join(FAULT_KINDS))
    params: dict[str, str] = {}
    if rest.strip():
        for item in rest.split(","):
            key, eq, value = item.partition("=")
            key, value = key.strip(), value.strip()
            if not eq or not key or not value:
                raise _fail(spec, f"{kind}: expected KEY=VALUE, got {item.strip()!r}")
            if key in params:
                raise _fail(spec, f"{kind}: {key} given twice")
            params[key] = value
    allowed_keys = set(_NUMERIC[kind]) | ({"channel"} if kind in _CHANNEL_KINDS else set())
    for key in params:
        if key not in allowed_keys:
            raise _fail(
                spec,
                f"{kind}: unknown key {key!r}",
                value=key,
                allowed=", ".join(sorted(allowed_keys)),
            )
    numbers: dict[str, float] = {}
    for key, (required, default, lo, hi) in _NUMERIC[kind].items():
        if key not in params:
            if required:
                raise _fail(spec, f"{kind}: {key} is required")
            numbers[key] = default
            continue
        try:
            number = float(params[key])
        except ValueError:
            raise _fail(spec, f"{kind}: {key} must be a number", value=params[key]) from None
        if math.isnan(number) or not lo <= number <= hi:
            raise _fail(
                spec, f"{kind}: {key} out of range", value=number, allowed=f"{lo:g} to {hi:g}"
            )
        numbers[key] = number
    channel = ""
    if kind in _CHANNEL_KINDS:
        channel = params.get("channel", "")
        if not channel:
            raise _fail(spec, f"{kind}: channel is required", allowed=", ".join(SENSOR_CHANNELS))
        if channel not in SENSOR_CHANNELS:
            raise _fail(
                spec, f"{kind}: unknown channel", value=channel, allowed=", ".join(SENSOR_CHANNELS)
            )
    acc = 0
    if kind == "gas-leak":
        if numbers["acc"] not in (1.0, 2.0):
            raise _fail(spec, "gas-leak: acc must be 1 or 2", value=numbers["acc"], allowed="1, 2")
        acc = int(numbers["acc"])
    return Fault(
        kind=kind,
        spec=text,
        at_s=numbers.get("at_s", 0.0),
        duration_s=numbers.get("duration_s", math.inf),
        channel=channel,
        acc=acc,
        rate_per_s=numbers.get("rate_pct_s", 0.0) / 100.0,
        peak_Pa=numbers.get("peak_MPa", 0.0) * 1e6,
        rise_s=numbers.get("rise_s", 0.0),
        fraction=numbers.get("fraction", 0.0),
        drift_per_s=numbers.get("rate_pct_min", 0.0) / 100.0 / 60.0,
        spikes_per_s=numbers.get("rate_per_s", 0.0),
        amplitude=numbers.get("amplitude_pct", 0.0) / 100.0,
    )


def parse_faults(specs: Iterable[str | Fault]) -> tuple[Fault, ...]:
    """Parse several specs (already parsed ``Fault`` objects pass through)."""
    return tuple(s if isinstance(s, Fault) else parse_fault(s) for s in specs)
