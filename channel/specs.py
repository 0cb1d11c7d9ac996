"""Channel specs: the pydantic config of every channel model, each discriminated by `kind`:
loss models, delay models, the sender's down-sampler (rate) and the receiver's policy.

A spec holds parameters only; `channel.loss.build_loss` turns a loss spec into a `LossModel`,
whose constructor validates again (so models built by hand are checked too),
`channel.delay.DelayModel` and `channel.timing` the others. Probabilities are in [0, 1], times
in seconds. Defaults follow iproute2's `tc netem` defaults where netem has the model.
The two Gilbert-Elliott kinds also take a loss rate and a mean burst (ours, `TwoForms`), and
`burst` (ours) is one outage of a given length at a seeded random time.
"""

import math
import os
from collections.abc import Mapping
from pathlib import Path
from statistics import NormalDist
from typing import Annotated, Any, ClassVar, Literal

from pydantic import (
    Field,
    SerializerFunctionWrapHandler,
    TypeAdapter,
    ValidationError,
    field_validator,
    model_serializer,
    model_validator,
)

from cpsnav.configbase import Strict, validate
from cpsnav.errors import ConfigError

Window = tuple[float, float]


def check_prob(kind: str, name: str, value: float) -> float:
    """`value` as a float in [0, 1], else ConfigError naming `kind.name`."""
    value = float(value)
    if not 0.0 <= value <= 1.0:
        raise ConfigError(f"{kind}.{name} must be in [0, 1], got {value!r}")
    return value


def check_positive(kind: str, name: str, value: float, allow_inf: bool = False) -> float:
    """`value` as a float > 0 (finite unless `allow_inf`), else ConfigError naming `kind.name`."""
    value = float(value)
    if not (value > 0.0 and (allow_inf or math.isfinite(value))):
        what = "a number > 0" if allow_inf else "a finite number > 0"
        raise ConfigError(f"{kind}.{name} must be {what}, got {value!r}")
    return value


def check_nonnegative(kind: str, name: str, value: float) -> float:
    """`value` as a finite float >= 0, else ConfigError naming `kind.name`."""
    value = float(value)
    if not (value >= 0.0 and math.isfinite(value)):
        raise ConfigError(f"{kind}.{name} must be a finite number >= 0, got {value!r}")
    return value


def check_sum(kind: str, names: tuple[str, str], a: float, b: float) -> None:
    """Two outgoing probabilities of one state must sum to at most 1."""
    if a + b > 1.0 + 1e-12:
        raise ConfigError(f"{kind}.{names[0]} + {kind}.{names[1]} must be in [0, 1], got {a + b!r}")


def check_span(kind: str, name: str, window: Any) -> Window:
    """A closed interval [a, b] of seconds with 0 <= a <= b < inf."""
    if len(window) != 2:
        raise ConfigError(f"{kind}.{name} must be [a, b], got {window!r}")
    a, b = float(window[0]), float(window[1])
    if not (0.0 <= a <= b and math.isfinite(b)):
        raise ConfigError(f"{kind}.{name} must satisfy 0 <= a <= b < inf, got {[a, b]}")
    return a, b


def check_windows(kind: str, name: str, windows: Any) -> list[Window]:
    """Time windows [start_s, end_s) with 0 <= start < end, returned sorted by start."""
    out = []
    for i, w in enumerate(windows):
        if len(w) != 2:
            raise ConfigError(f"{kind}.{name}[{i}] must be [start_s, end_s], got {w!r}")
        start, end = float(w[0]), float(w[1])
        if not (0.0 <= start < end and math.isfinite(end)):
            raise ConfigError(
                f"{kind}.{name}[{i}] must satisfy 0 <= start_s < end_s < inf, got {[start, end]}"
            )
        out.append((start, end))
    return sorted(out)


Prob = Annotated[float, Field(ge=0, le=1)]
Seconds = Annotated[float, Field(gt=0, allow_inf_nan=False)]


class Bernoulli(Strict):
    """Independent losses with probability p."""

    kind: Literal["bernoulli"] = "bernoulli"
    p: Prob


LossRate = Annotated[float, Field(ge=0, lt=1)]
MeanBurst = Annotated[float, Field(ge=1, allow_inf_nan=False)]
RATE_ASSUMES = {"loss_bad": 1.0, "loss_good": 0.0}


class TwoForms(Strict):
    """Ours: a two-state spec given by its own parameters (`NATIVE`) or by a loss rate and a
    mean burst (`RATE`), which `from_rate` converts to the native ones before the fields are
    validated, for loss_bad = 1 and loss_good = 0 (the simple Gilbert model; other values are
    refused with the rate form). Exactly one form is given. The spec holds both forms (the
    rate form's fields stay None when the native one is given); its dump holds only the given
    form, so a dumped spec reloads and `--set` can change a field of that form.
    """

    NATIVE: ClassVar[tuple[str, str]]
    RATE: ClassVar[tuple[str, str]]
    RATE_TYPES: ClassVar[tuple[TypeAdapter, TypeAdapter]]

    @classmethod
    def from_rate(cls, loss_rate: float, burst: float) -> dict[str, float]:
        """The native parameters of the rate form."""
        raise NotImplementedError

    @model_validator(mode="before")
    @classmethod
    def _one_form(cls, data: Any) -> Any:
        if not isinstance(data, Mapping):
            return data
        native = [n for n in cls.NATIVE if data.get(n) is not None]
        rate = [n for n in cls.RATE if data.get(n) is not None]
        forms = f"give {' and '.join(cls.NATIVE)}, or {' and '.join(cls.RATE)}"
        if native and rate:
            raise ValueError(f"{forms}, not both (got {', '.join(native + rate)})")
        if len(native) < 2 and len(rate) < 2:
            raise ValueError(f"{forms} (got {', '.join(native + rate) or 'neither'})")
        return cls._convert(data) if rate else data

    @classmethod
    def _convert(cls, data: Mapping) -> Any:
        fixed = [f"{n} = {data[n]!r}" for n, v in RATE_ASSUMES.items() if data.get(n, v) != v]
        if fixed:
            raise ValueError(
                f"{', '.join(fixed)} cannot go with {' and '.join(cls.RATE)}: the conversion "
                f"assumes loss_bad = 1 and loss_good = 0 (give {' and '.join(cls.NATIVE)})"
            )
        try:
            values = [t.validate_python(data[n]) for t, n in zip(cls.RATE_TYPES, cls.RATE,
                                                                   strict=True)]
        except ValidationError:
            return data  # the fields' own validation names the bad value
        return {**data, **cls.from_rate(*values)}

    @property
    def given_form(self) -> tuple[str, str]:
        """The names of the form that was given."""
        return self.NATIVE if getattr(self, self.RATE[0]) is None else self.RATE

    @model_serializer(mode="wrap")
    def _dump_given_form(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        drop = self.RATE if self.given_form == self.NATIVE else self.NATIVE
        return {k: v for k, v in handler(self).items() if k not in drop}


class GilbertElliott(TwoForms):
    """netem `loss gemodel p r 1-h 1-k`: loss_bad = 1-h, loss_good = 1-k (netem defaults 1, 0).

    Or (ours) `loss_rate` and `mean_burst` (packets), for loss_bad = 1, loss_good = 0: the
    Gilbert model's mean burst is 1/r and its long-run loss p / (p + r) (Gilbert 1960; netem's
    gemodel, see `channel.loss.markov`), so r = 1 / mean_burst and
    p = r loss_rate / (1 - loss_rate). p <= 1 needs mean_burst >= loss_rate / (1 - loss_rate);
    loss_rate 0 gives p = 0 (no loss).
    """

    NATIVE = ("p", "r")
    RATE = ("loss_rate", "mean_burst")
    RATE_TYPES = (TypeAdapter(LossRate), TypeAdapter(MeanBurst))

    kind: Literal["gilbert_elliott"] = "gilbert_elliott"
    p: Prob | None = None  # good -> bad
    r: Prob | None = None  # bad -> good
    loss_rate: LossRate | None = None
    mean_burst: MeanBurst | None = None
    loss_bad: Prob = 1.0
    loss_good: Prob = 0.0

    @classmethod
    def from_rate(cls, loss_rate: float, burst: float) -> dict[str, float]:
        r = 1.0 / burst
        p = r * loss_rate / (1.0 - loss_rate)
        if p > 1.0 + 1e-12:
            raise ValueError(
                f"loss_rate {loss_rate} with mean_burst {burst} is impossible: it needs "
                f"p = loss_rate / (mean_burst (1 - loss_rate)) = {p:.4g} > 1 (gaps shorter than "
                f"one packet); loss_rate {loss_rate} needs mean_burst >= loss_rate / "
                f"(1 - loss_rate) = {loss_rate / (1.0 - loss_rate):.4g}"
            )
        return {"p": min(p, 1.0), "r": r}


class FourState(Strict):
    """netem `loss state p13 p31 p32 p23 p14`; states 1 gap-received, 2 burst-received,
    3 burst-lost, 4 gap-lost (isolated). Defaults as iproute2: p31 = 1-p13, p32 = 0, p23 = 1,
    p14 = 0."""

    kind: Literal["four_state"] = "four_state"
    p13: Prob
    p31: Prob
    p32: Prob = 0.0
    p23: Prob = 1.0
    p14: Prob = 0.0

    @model_validator(mode="before")
    @classmethod
    def _netem_default_p31(cls, data: Any) -> Any:
        p13 = data.get("p13") if isinstance(data, Mapping) else None
        if isinstance(p13, int | float) and "p31" not in data:
            data = {**data, "p31": 1.0 - p13}
        return data

    @model_validator(mode="after")
    def _sums(self) -> "FourState":
        check_sum(self.kind, ("p13", "p14"), self.p13, self.p14)
        check_sum(self.kind, ("p31", "p32"), self.p31, self.p32)
        return self


class TimedGilbertElliott(TwoForms):
    """Two states with exponential sojourns (means in seconds), starting good at t = 0.
    Links naming the same `radio` share its state (give them the same means).

    Or (ours) `loss_rate` and `mean_burst_s` (the mean bad sojourn), for loss_bad = 1,
    loss_good = 0, where the long-run fraction of time in bad, mean_bad_s / (mean_good_s +
    mean_bad_s), is the loss rate: mean_bad_s = mean_burst_s and mean_good_s = mean_burst_s
    (1 - loss_rate) / loss_rate. loss_rate 0 is held as mean_good_s = inf (the link never
    leaves good: no loss; the model special-cases it); a mean_good_s given directly must be
    finite (a dump holds the given form, and JSON has no inf).
    """

    NATIVE = ("mean_good_s", "mean_bad_s")
    RATE = ("loss_rate", "mean_burst_s")
    RATE_TYPES = (TypeAdapter(LossRate), TypeAdapter(Seconds))

    kind: Literal["timed_gilbert_elliott"] = "timed_gilbert_elliott"
    mean_good_s: Annotated[float, Field(gt=0, allow_inf_nan=True)] | None = None  # inf: never bad
    mean_bad_s: Seconds | None = None
    loss_rate: LossRate | None = None
    mean_burst_s: Seconds | None = None
    loss_good: Prob = 0.0
    loss_bad: Prob = 1.0
    radio: str | None = None

    @classmethod
    def from_rate(cls, loss_rate: float, burst: float) -> dict[str, float]:
        good = math.inf if loss_rate == 0.0 else burst * (1.0 - loss_rate) / loss_rate
        return {"mean_good_s": good, "mean_bad_s": burst}

    def switches(self, duration_s: float) -> float:
        """The expected number of state switches in `duration_s` (what a run must draw)."""
        return 2.0 * duration_s / (self.mean_good_s + self.mean_bad_s)

    @model_validator(mode="after")
    def _finite_given_means(self) -> "TimedGilbertElliott":
        if self.loss_rate is None and math.isinf(self.mean_good_s):
            raise ValueError("mean_good_s must be finite; for a link that never goes bad give "
                             "loss_rate: 0 with mean_burst_s")
        return self


class Outages(Strict):
    """Scripted windows [start_s, end_s): every message sent inside one is lost."""

    kind: Literal["outages"] = "outages"
    windows: list[Window]

    @model_validator(mode="after")
    def _windows(self) -> "Outages":
        check_windows(self.kind, "windows", self.windows)
        return self


class Burst(Strict):
    """Ours: one outage of `length_s` seconds whose start is drawn uniformly in `window`
    [a, b] from the link's stream (see `channel.loss.scripted.Burst`): every message sent in
    [start, start + length_s) is lost; length_s = 0 loses nothing."""

    kind: Literal["burst"] = "burst"
    length_s: Annotated[float, Field(ge=0, allow_inf_nan=False)]
    window: Window

    @model_validator(mode="after")
    def _window(self) -> "Burst":
        check_span(self.kind, "window", self.window)
        return self


class Trace(Strict):
    """Replay: per-packet `losses` (0/1, indexed by seq), time `intervals`, or a `path`.

    `path` names a file: per-packet 0/1 (text, one per line or whitespace/comma separated, or a
    JSON list), or a JSON/YAML mapping with `losses` or `intervals`. `beyond` says what happens
    past the end of a per-packet trace: "wrap" (seq modulo the length) or "deliver" (no loss).
    """

    kind: Literal["trace"] = "trace"
    losses: list[Literal[0, 1]] | None = None
    intervals: list[Window] | None = None
    path: str | None = None
    beyond: Literal["wrap", "deliver"] = "wrap"

    @field_validator("path")
    @classmethod
    def _file_exists(cls, v: str | None) -> str | None:
        if v is not None and not Path(v).is_file():
            raise ValueError(f"no trace file {v!r} (from {os.getcwd()})")
        return v

    @model_validator(mode="after")
    def _one_source(self) -> "Trace":
        given = [n for n in ("losses", "intervals", "path") if getattr(self, n) is not None]
        if len(given) != 1:
            raise ValueError(f"give exactly one of losses, intervals, path (got {given or 'none'})")
        if self.losses is not None and not self.losses:
            raise ValueError("losses must not be empty")
        if self.intervals is not None:
            check_windows(self.kind, "intervals", self.intervals)
        return self


LossSpec = Annotated[
    Bernoulli | GilbertElliott | FourState | TimedGilbertElliott | Outages | Burst | Trace,
    Field(discriminator="kind"),
]

_LOSS: TypeAdapter = TypeAdapter(LossSpec)


def parse_loss_spec(data: Any, source: str = "loss spec") -> LossSpec:
    """Validate a mapping as a LossSpec; ConfigError with field path and value otherwise."""
    return validate(_LOSS, source, data)


def check_shared_radios(specs_by_link: Mapping[str, list[LossSpec]]) -> None:
    """Links naming one radio must agree on its sojourn means (else they cannot share a state)."""
    seen: dict[str, tuple[str, float, float]] = {}
    for link, specs in specs_by_link.items():
        for spec in specs:
            if not isinstance(spec, TimedGilbertElliott) or spec.radio is None:
                continue
            means = (spec.mean_good_s, spec.mean_bad_s)
            first = seen.setdefault(spec.radio, (link, *means))
            if first[1:] != means:
                raise ConfigError(
                    f"radio {spec.radio!r}: links {first[0]!r} and {link!r} give different "
                    f"(mean_good_s, mean_bad_s): {first[1:]} vs {means}"
                )


# --- delay -------------------------------------------------------------------------------


DelaySeconds = Annotated[float, Field(ge=0)]
PositiveSeconds = Annotated[float, Field(gt=0)]
STD_NORMAL = NormalDist()


class ConstantDelay(Strict):
    kind: Literal["constant"] = "constant"
    base_s: DelaySeconds = 0.0

    @property
    def mean_s(self) -> float:
        return self.base_s


class UniformDelay(Strict):
    kind: Literal["uniform"] = "uniform"
    base_s: DelaySeconds = 0.0
    jitter_s: PositiveSeconds

    @property
    def mean_s(self) -> float:
        return self.base_s + self.jitter_s / 2


class NormalDelay(Strict):
    kind: Literal["normal"] = "normal"
    base_s: DelaySeconds = 0.0
    sigma_s: PositiveSeconds
    max_s: PositiveSeconds | None = None

    @model_validator(mode="after")
    def _upper_above_base(self) -> "NormalDelay":
        if self.max_s is not None and self.max_s <= self.base_s:
            raise ValueError(f"max_s must be > base_s = {self.base_s}, got {self.max_s}")
        return self

    def bounds(self) -> tuple[float, float]:
        """The standardised truncation bounds (a, b)."""
        hi = math.inf if self.max_s is None else (self.max_s - self.base_s) / self.sigma_s
        return -self.base_s / self.sigma_s, hi

    @property
    def mean_s(self) -> float:
        a, b = self.bounds()
        pdf = STD_NORMAL.pdf
        mass = STD_NORMAL.cdf(b) - STD_NORMAL.cdf(a)
        pdf_b = 0.0 if math.isinf(b) else pdf(b)
        return self.base_s + self.sigma_s * (pdf(a) - pdf_b) / mass


class ParetoDelay(Strict):
    kind: Literal["pareto"] = "pareto"
    base_s: DelaySeconds = 0.0
    shape: Annotated[float, Field(gt=0)]
    scale: PositiveSeconds

    @property
    def mean_s(self) -> float:
        if self.shape <= 1:
            return math.inf
        return self.base_s + self.scale * self.shape / (self.shape - 1)


DelaySpec = Annotated[
    ConstantDelay | UniformDelay | NormalDelay | ParetoDelay, Field(discriminator="kind")
]
_DELAY: TypeAdapter = TypeAdapter(DelaySpec)


def parse_delay_spec(data: object, source: str = "delay spec") -> DelaySpec:
    """Validate a mapping as a DelaySpec; ConfigError naming the parameter and range otherwise."""
    return validate(_DELAY, source, data)


# --- rate and receiver ---------------------------------------------------------------------


class NoRate(Strict):
    kind: Literal["none"] = "none"


class EveryN(Strict):
    kind: Literal["every_n"] = "every_n"
    n: Annotated[int, Field(ge=1)]


class MaxHz(Strict):
    kind: Literal["max_hz"] = "max_hz"
    hz: Annotated[float, Field(gt=0)]


RateSpec = Annotated[NoRate | EveryN | MaxHz, Field(discriminator="kind")]


class ReceiverSpec(Strict):
    kind: Literal["hold", "zero", "hold_then_zero"] = "hold"
    timeout_s: Annotated[float, Field(gt=0)] | None = None

    @model_validator(mode="after")
    def _timeout_matches_kind(self) -> "ReceiverSpec":
        if self.kind == "hold" and self.timeout_s is not None:
            raise ValueError("timeout_s is not used by kind 'hold'; remove it")
        if self.kind != "hold" and self.timeout_s is None:
            raise ValueError(f"kind {self.kind!r} needs timeout_s > 0")
        return self
