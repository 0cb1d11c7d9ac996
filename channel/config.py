"""Shim configuration: links (keys, loss stack, delay, deadline, rate, receiver) and Zenoh.

`load_shim_config` reads a YAML or JSON file and raises `ConfigError` naming the file, the
field path and the value, like `cpsnav.config.load_scenario`.
"""

import os
import re
from typing import Annotated

from pydantic import Field, field_validator, model_validator

from channel.specs import (
    ConstantDelay,
    DelaySpec,
    LossSpec,
    NoRate,
    RateSpec,
    ReceiverSpec,
    check_shared_radios,
)
from cpsnav.configbase import Strict, read_mapping, validate
from cpsnav.endpoints import check_endpoint

_KEY_CHUNK = re.compile(r"^[^*$#?\s]+$")
_NAME = re.compile(r"^[A-Za-z0-9_.>-]+$")


def check_key(key: str) -> str:
    """A concrete Zenoh key expression: non-empty '/'-separated chunks, no wildcards."""
    chunks = key.split("/")
    if not key or not all(_KEY_CHUNK.match(c) for c in chunks):
        raise ValueError(
            f"expected a key like 'a/b/c' (non-empty chunks, no wildcards * $ # ?), got {key!r}"
        )
    return key


def check_link_name(name: str) -> str:
    """A link name: letters, digits, '_', '.', '-', '>' (an edge's "a.b->c.d" qualifies)."""
    if not _NAME.match(name):
        raise ValueError(f"link names use letters, digits, '_', '.', '-', '>' only, got {name!r}")
    return name


class ChannelConfig(Strict):
    """The channel models of one link: loss stack, delay, deadline, rate, receiver policy."""

    loss: list[LossSpec] = []
    delay: DelaySpec = ConstantDelay()
    deadline_s: Annotated[float, Field(gt=0)] | None = None
    rate: RateSpec = NoRate()
    reorder: bool = False
    receiver: ReceiverSpec = ReceiverSpec()


class LinkConfig(ChannelConfig):
    """One directed link of the shim: messages on `source` are republished on
    `destination`, through the link's channel (the ChannelConfig fields)."""

    name: Annotated[str, Field(min_length=1)]
    source: str
    destination: str

    @field_validator("name")
    @classmethod
    def _name_chars(cls, v: str) -> str:
        return check_link_name(v)

    @field_validator("source", "destination")
    @classmethod
    def _concrete_key(cls, v: str) -> str:
        return check_key(v)

    @model_validator(mode="after")
    def _distinct_keys(self) -> "LinkConfig":
        if self.source == self.destination:
            raise ValueError(f"source and destination must differ (both {self.source!r})")
        return self


class ZenohEndpoints(Strict):
    """Where the node's Zenoh session listens and connects (loopback only); with no `listen`
    endpoint it listens on a port the OS picks (see cpsnav.zenoh_session)."""

    listen: list[str] = []
    connect: list[str] = []

    @field_validator("listen")
    @classmethod
    def _listen(cls, v: list[str]) -> list[str]:
        return [check_endpoint(e, allow_port_zero=True) for e in v]

    @field_validator("connect")
    @classmethod
    def _connect(cls, v: list[str]) -> list[str]:
        return [check_endpoint(e, allow_port_zero=False) for e in v]


class ShimConfig(Strict):
    """The shim node: its links, seed, key prefix (readiness, fates) and Zenoh endpoints."""

    seed: Annotated[int, Field(ge=0)] = 0
    prefix: str = "cpsnav"
    name: Annotated[str, Field(min_length=1)] = "shim"
    links: Annotated[list[LinkConfig], Field(min_length=1)]
    zenoh: ZenohEndpoints = ZenohEndpoints()
    publish_fates: bool = False

    @field_validator("prefix")
    @classmethod
    def _prefix_key(cls, v: str) -> str:
        return check_key(v)

    @model_validator(mode="after")
    def _graph(self) -> "ShimConfig":
        names = [link.name for link in self.links]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"link names must be unique; repeated: {dupes}")
        check_shared_radios({link.name: list(link.loss) for link in self.links})
        sources = {link.source: link.name for link in self.links}
        for link in self.links:
            if link.destination in sources:
                raise ValueError(
                    f"link {link.name!r} publishes on {link.destination!r}, the source of link "
                    f"{sources[link.destination]!r}: the shim would feed itself"
                )
        return self

    @property
    def ready_key(self) -> str:
        return f"{self.prefix}/ready/{self.name}"

    def fates_key(self, link: str) -> str:
        return f"{self.prefix}/fates/{link}"


def parse_shim_config(data: dict, source: str = "<shim config>") -> ShimConfig:
    """Validate a shim config mapping; ConfigError with `source`, field path and value."""
    return validate(ShimConfig, source, data)


def load_shim_config(path: str | os.PathLike) -> ShimConfig:
    """Load and validate a shim config file; raise ConfigError with file, field path, value."""
    return parse_shim_config(read_mapping(path), str(path))
