"""Build loss models from specs: one model, or a link's stack of them."""

from channel import specs
from channel.loss.base import LossModel, NoLoss, stream_key
from channel.loss.bernoulli import Bernoulli
from channel.loss.markov import FourState, GilbertElliott
from channel.loss.scripted import Burst, PacketTrace, Windows, read_trace_spec_file
from channel.loss.stack import LossStack
from channel.loss.timed import TimedGilbertElliott


def build_loss(spec: specs.LossSpec, seed: int, link: str) -> LossModel:
    """The model of `spec` on `link`, drawing from streams keyed by `link` under `seed`."""
    match spec:
        case specs.Bernoulli():
            return Bernoulli(spec.p, seed=seed, link=link)
        case specs.GilbertElliott():
            return GilbertElliott(spec.p, spec.r, spec.loss_bad, spec.loss_good, seed=seed,
                                  link=link)
        case specs.FourState():
            return FourState(spec.p13, spec.p31, spec.p32, spec.p23, spec.p14, seed=seed,
                             link=link)
        case specs.TimedGilbertElliott():
            return TimedGilbertElliott(spec.mean_good_s, spec.mean_bad_s, spec.loss_good,
                                       spec.loss_bad, spec.radio, seed=seed, link=link)
        case specs.Outages():
            return Windows(spec.windows)
        case specs.Burst():
            return Burst(spec.length_s, spec.window, seed=seed, link=link)
        case specs.Trace():
            losses, intervals = spec.losses, spec.intervals
            if spec.path is not None:
                losses, intervals = read_trace_spec_file(spec.path)
            if intervals is not None:
                return Windows(intervals, kind="trace")
            return PacketTrace(losses, spec.beyond)
    raise TypeError(f"not a loss spec: {spec!r}")


def build_loss_stack(spec_list: list[specs.LossSpec], seed: int, link: str) -> LossModel:
    """A link's models: lost if any drops the message; [] never loses. Member i > 0 draws from
    streams keyed f"{link}#{i}", so a one-model stack equals `build_loss(spec, seed, link)`."""
    models = [build_loss(s, seed, stream_key(link, i)) for i, s in enumerate(spec_list)]
    if not models:
        return NoLoss()
    return models[0] if len(models) == 1 else LossStack(models)
