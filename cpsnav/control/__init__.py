"""Tracking control: reference generator (24), errors (25)-(26), the switching SMC (35) and the
Fig. 21 baselines, all behind `command(xe, ye, te, vd, wd) -> (v, w)` in the convention (25)."""

from cpsnav.config import ControllerConfig
from cpsnav.control.kanayama import KanayamaController
from cpsnav.control.reference import ReferenceGenerator
from cpsnav.control.smc import SwitchingSMC, surfaces
from cpsnav.control.tracking import error_dynamics, tracking_error
from cpsnav.control.yang_kim import YangKimSMC
from cpsnav.errors import ConfigError
from cpsnav.loader import load_object

Controller = SwitchingSMC | KanayamaController | YangKimSMC

__all__ = [
    "Controller",
    "KanayamaController",
    "ReferenceGenerator",
    "SwitchingSMC",
    "YangKimSMC",
    "error_dynamics",
    "make_controller",
    "surfaces",
    "tracking_error",
]


def _user_law(config: ControllerConfig):
    cls = load_object(config.law, "controller.law")
    try:
        law = cls(**config.params)
    except Exception as e:  # noqa: BLE001 - user code: any failure is a config error
        raise ConfigError(f"controller.law {config.law!r}: {type(e).__name__} building it "
                          f"from controller.params {config.params!r}: {e}") from e
    if not callable(getattr(law, "command", None)):
        raise ConfigError(f"controller.law {config.law!r} has no method "
                          f"command(xe, ye, te, vd, wd) -> (v, w)")
    return law


def make_controller(config: ControllerConfig):
    """The controller `config.law` or `config.kind` names, with its gains or params (Yang &
    Kim run at `rate_hz`)."""
    if config.law is not None:
        return _user_law(config)
    if config.kind == "switching_smc":
        return SwitchingSMC(config.k1, config.k2)
    if config.kind == "kanayama":
        return KanayamaController(**config.kanayama.model_dump())
    return YangKimSMC(**config.yang_kim.model_dump(), period_s=1.0 / config.rate_hz)
