"""Loss models for channel links: Bernoulli, netem's Gilbert-Elliott and 4-state models,
time-based Gilbert-Elliott, scripted outages, a burst at a seeded time, trace replay, and stacks
of them."""

from channel.loss.base import LossDecision, LossModel
from channel.loss.build import build_loss, build_loss_stack

__all__ = ["LossDecision", "LossModel", "build_loss", "build_loss_stack"]
