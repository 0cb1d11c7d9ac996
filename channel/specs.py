"""Channel specs: the pydantic config of every channel model, each discriminated by `kind`:
loss models, delay models, the sender's down-sampler (rate) and the receiver's policy.

A spec holds parameters only; `channel.loss.build_loss` turns a loss spec into a `LossModel`,
whose constructor validates again (so models built by hand are checked too),
`channel.delay.DelayModel` and `channel.timing` the others. Probabilities are in [0, 1], times
in seconds. Defaults follow iproute2's `tc netem` defaults where netem has the model.
"""

import math
from collections.abc import Mapping
from statistics import NormalDist
from typing import Annotated, Any, Literal

from pydantic import Field, TypeAdapter, model_validator

from cpsnav.configbase import Strict, validate
from cpsnav.errors import ConfigError

Window = tuple[float, float]


def check_prob(kind: str, name: str, value: float) -> float:
    """`value` as a float in [0, 1], else ConfigError naming `kind.name`."""
    value = float(value)
    if not 0.0 <= value <= 1.0:
        raise ConfigError(f"{kind}.{name} must be in [0, 1], got {value!r}")
    return value


def check_positive(kind: str, name: str, value: float) -> float:
    """`value` as a finite float > 0, else ConfigError naming `kind.name`."""
    value = float(value)
    if not (value > 0.0 and math.isfinite(value)):
        raise ConfigError(f"{kind}.{name} must be a finite number > 0, got {value!r}")
    return value


def check_sum(kind: str, names: tuple[str, str], a: float, b: float) -> None:
    """Two outgoing probabilities of one state must sum to at most 1."""
    if a + b > 1.0 + 1e-12:
        raise ConfigError(f"{kind}.{names[0]} + {kind}.{names[1]} must be in [0, 1], got {a + b!r}")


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


class GilbertElliott(Strict):
    """netem `loss gemodel p r 1-h 1-k`: loss_bad = 1-h, loss_good = 1-k (netem defaults 1, 0)."""

    kind: Literal["gilbert_elliott"] = "gilbert_elliott"
    p: Prob  # good -> bad
    r: Prob  # bad -> good
    loss_bad: Prob = 1.0
    loss_good: Prob = 0.0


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


class TimedGilbertElliott(Strict):
    """Two states with exponential sojourns (means in seconds), starting good at t = 0.
    Links naming the same `radio` share its state (give them the same means)."""

    kind: Literal["timed_gilbert_elliott"] = "timed_gilbert_elliott"
    mean_good_s: Seconds
    mean_bad_s: Seconds
    loss_good: Prob = 0.0
    loss_bad: Prob = 1.0
    radio: str | None = None


class Outages(Strict):
    """Scripted windows [start_s, end_s): every message sent inside one is lost."""

    kind: Literal["outages"] = "outages"
    windows: list[Window]

    @model_validator(mode="after")
    def _windows(self) -> "Outages":
        check_windows(self.kind, "windows", self.windows)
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
    Bernoulli | GilbertElliott | FourState | TimedGilbertElliott | Outages | Trace,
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
