"""Time-based Gilbert-Elliott: a continuous-time good/bad chain evaluated at each send time.

State: good/bad as a function of time, good at t = 0 (t < 0 counts as 0). Sojourn k lasts
-mean_k ln(1 - v_k) seconds, mean_k = mean_good_s for even k and mean_bad_s for odd k, with v_k
the k-th draw of stream (radio key, "sojourns"); the radio key is "radio:<name>" when a radio is
named (links naming it share the state), else the link. Switching times are cumulated lazily in
fixed blocks of draws, in index order, so state(t) is the same for any query order and process.
Message seq is lost iff its draw u_seq of (link, "losses") is < loss_good or loss_bad, by the
state at t_send.

mean_good_s = inf: the state stays good (no switch is drawn).

Theory: loss rate = pi_G loss_good + pi_B loss_bad, pi_B = mean_bad_s / (mean_good_s +
mean_bad_s) (0 for mean_good_s = inf), pi_G = 1 - pi_B.
The mean burst depends on the send times (None); for periodic sends at rate f the sampled state
is exactly a Gilbert-Elliott chain (see `sampled`).
"""

import math

import numpy as np

from channel.loss.base import LossDecision, LossModel, check_seq, check_seqs, check_times, draws
from channel.seeding import BLOCK, DrawStream
from channel.specs import GilbertElliott as GilbertElliottSpec
from channel.specs import check_positive, check_prob
from cpsnav.numerics import libm


class TimedGilbertElliott(LossModel):
    kind = "timed_gilbert_elliott"
    labels = ("good", "bad")

    def __init__(self, mean_good_s: float, mean_bad_s: float, loss_good: float = 0.0,
                 loss_bad: float = 1.0, radio: str | None = None, *, seed: int, link: str):
        self.mean_good_s = check_positive(self.kind, "mean_good_s", mean_good_s, allow_inf=True)
        self.mean_bad_s = check_positive(self.kind, "mean_bad_s", mean_bad_s)
        self.loss_good = check_prob(self.kind, "loss_good", loss_good)
        self.loss_bad = check_prob(self.kind, "loss_bad", loss_bad)
        self.radio = radio
        key = f"radio:{radio}" if radio is not None else link
        self._sojourns = DrawStream(seed, key, "sojourns")
        self._losses = DrawStream(seed, link, "losses")
        self._switch = np.empty(0)  # switch k ends sojourn k
        self._means = np.where(np.arange(BLOCK) % 2 == 0, self.mean_good_s, self.mean_bad_s)

    def _extend_to(self, t_max: float) -> None:
        while self._switch.size == 0 or self._switch[-1] <= t_max:
            v = self._sojourns.range(self._switch.size, BLOCK)
            offset = self._switch[-1] if self._switch.size else 0.0
            # the C library's log1p, not numpy's (cpsnav.numerics)
            block = offset + np.cumsum(-self._means * libm(math.log1p, -v))
            self._switch = np.concatenate([self._switch, block])

    def states(self, t: np.ndarray) -> np.ndarray:
        """State codes (0 good, 1 bad) at times t: the parity of the switches at or before t."""
        t = np.maximum(np.asarray(t, dtype=np.float64), 0.0)
        if t.size and math.isfinite(self.mean_good_s):
            self._extend_to(float(t.max()))
        return (np.searchsorted(self._switch, t, side="right") % 2).astype(np.int8)

    def decide(self, seq: int, t_send: float) -> LossDecision:
        state = int(self.states(np.array([float(t_send)]))[0])
        u = self._losses.at(check_seq(seq))
        return LossDecision(u < (self.loss_bad if state else self.loss_good), self.labels[state])

    def decide_batch(self, seqs, t_send=None):
        seqs = check_seqs(seqs)
        codes = self.states(check_times(t_send, seqs.size, self.kind))
        u = draws(self._losses, seqs)
        return u < np.where(codes == 1, self.loss_bad, self.loss_good), codes

    @property
    def pi_bad(self) -> float:
        """The long-run fraction of time in the bad state."""
        return self.mean_bad_s / (self.mean_good_s + self.mean_bad_s)

    @property
    def loss_rate(self) -> float:
        return (1.0 - self.pi_bad) * self.loss_good + self.pi_bad * self.loss_bad

    def sampled(self, rate_hz: float) -> GilbertElliottSpec:
        """The equivalent netem Gilbert-Elliott chain for sends at t = seq / rate_hz: with
        nu = 1/mean_good_s + 1/mean_bad_s and dt = 1/rate_hz, p = pi_B (1 - exp(-nu dt)) and
        r = pi_G (1 - exp(-nu dt)); exact in distribution, the loss drawn from the state at t."""
        rate_hz = check_positive(self.kind, "rate_hz", rate_hz)
        mix = -math.expm1(-(1.0 / self.mean_good_s + 1.0 / self.mean_bad_s) / rate_hz)
        return GilbertElliottSpec(
            p=self.pi_bad * mix,
            r=(1.0 - self.pi_bad) * mix,
            loss_bad=self.loss_bad,
            loss_good=self.loss_good,
        )
