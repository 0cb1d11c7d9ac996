"""cpsnav: a networked cyber-physical-system emulator for a vision-guided P3-DX.

The Python API (cpsnav.api): `cpsnav.load_scenario(path, sets=[...])`,
`cpsnav.run(config, out=None, *, seed, transport, mode, duration, overwrite, hosts) -> Summary`
(`hosts`: a `cpsnav.Hosts`, for a scenario deployed over several hosts). They are imported
on first use, so importing a part of cpsnav never loads the whole.
"""

__version__ = "0.1.0"
_API = ("load_scenario", "run", "Summary", "Hosts")


def __getattr__(name: str):
    if name in _API:
        from cpsnav import api

        return getattr(api, name)
    raise AttributeError(f"module 'cpsnav' has no attribute {name!r}")
