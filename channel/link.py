"""One link of the channel: down-sampler, loss stack, delay, FIFO and deadline.

State: the link's sequence counter, the channel index (messages past the down-sampler, fed
to the loss stack as its seq 0, 1, 2, ...), the down-sampler's state, the last send time and
the FIFO horizon (the latest delivery time so far). Input: t_send (s, non-decreasing).
Output: a `FateRecord`. Parameters: the link's name (it keys the random streams), its
`ChannelConfig` and the run seed. This is the channel's single entry point: the lockstep
buses and the shim build every Link this way.

Per message, in order:
1. the down-sampler may skip it: fate "dropped", state "rate" (the message never reaches the
   radio, so it does not advance the loss models);
2. the loss stack decides at its channel index: fate "dropped" with the model state;
3. delay d = delay(seq); arrival t_send + d, and with FIFO (the default) never before the
   previous arrival of this link: t_deliver = max(t_send + d, previous t_deliver). Lost
   messages do not move the horizon; late ones do (they still occupy the in-order path and
   are discarded by the receiver);
4. fate "late" if t_deliver > t_send + deadline_s, else "delivered".
Everything is a function of (seed, link name, seq, and the send times), never of wall clock.
"""

from channel.config import ChannelConfig
from channel.delay import DelayModel
from channel.loss import build_loss_stack
from channel.loss.base import NoLoss
from channel.records import RATE_STATE, FateRecord
from channel.specs import ConstantDelay, NoRate
from channel.timing import RateLimiter


class Link:
    """Decides the fate of each message sent on one link: `send(t_send) -> FateRecord`."""

    def __init__(self, name: str, channel: ChannelConfig, seed: int):
        self.name = name
        self.channel = channel
        self._rate = None if isinstance(channel.rate, NoRate) else RateLimiter(channel.rate)
        self._fifo = not channel.reorder
        self._deadline = channel.deadline_s
        self._loss = build_loss_stack(list(channel.loss), seed, name)
        self._delay = DelayModel(channel.delay, seed, name)
        self._seq = 0
        self._channel_index = 0
        self._t_last: float | None = None
        self._horizon = float("-inf")
        # ours: no down-sampler, loss, delay or deadline, so every message is delivered as
        # it is sent, and `send` says so without asking the models (the same records; the
        # channel index and the FIFO horizon are then never read)
        self._ideal = (self._rate is None and isinstance(self._loss, NoLoss)
                       and channel.delay == ConstantDelay() and self._deadline is None)

    def send(self, t_send: float) -> FateRecord:
        if self._t_last is not None and t_send < self._t_last:
            raise ValueError(
                f"link {self.name!r}: t_send must not decrease ({t_send} < {self._t_last})"
            )
        self._t_last = t_send
        seq, self._seq = self._seq, self._seq + 1
        if self._ideal:
            return FateRecord(self.name, seq, t_send, "delivered", NoLoss.labels[0], t_send)
        if self._rate is not None and not self._rate.accept(t_send):
            return FateRecord(self.name, seq, t_send, "dropped", RATE_STATE)
        decision = self._loss.decide(self._channel_index, t_send)
        self._channel_index += 1
        if decision.lost:
            return FateRecord(self.name, seq, t_send, "dropped", decision.state)
        t_deliver = t_send + self._delay.delay(seq)
        if self._fifo:
            if t_deliver < self._horizon:
                t_deliver = self._horizon
            self._horizon = t_deliver
        late = self._deadline is not None and t_deliver > t_send + self._deadline
        return FateRecord(
            self.name, seq, t_send, "late" if late else "delivered", decision.state, t_deliver
        )
