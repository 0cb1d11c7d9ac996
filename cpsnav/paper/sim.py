"""`cpsnav paper sim`: Section VII, the four tracking cases, for the switching SMC (35) and the
two Fig. 21 baselines (Kanayama 1990, and an SMC on the surfaces NOTES.md attributes to Yang &
Kim 1999, not checked against that paper: see cpsnav/control/yang_kim.py).

Set-up (Section VII, NOTES.md; read from the cases' process-graph scenarios
configs/paper/section7_<case>.yaml into a Section7Config, so both versions share it): robot
q(0) = [3, -3, -1]; reference (24) starting at the origin with heading 0 (the paper does not
say; this is ours); v(0) = w(0) = 0; k1 = 5, k2 = 2; no actuator limits. Cases: set point
(v_d = w_d = 0), line (v_d = 2, w_d = 0), circle (v_d = 2, w_d = 1), random:
v_d(t) = 1 + 0.5 sin(f0 t + p0), w_d(t) = sum of three sines, amplitudes in [0.1, 0.4] rad/s,
frequencies in [0.2, 1.0] rad/s and phases drawn from np.random.default_rng(random_path_seed)
(smooth, with analytic dv_d/dt; cpsnav.control.paths).

Integration: robot (1) and reference (24) together, classic RK4 at the scenarios' plant rate
(1 kHz). Memoryless laws (the SMC, Kanayama) are evaluated at every RK4 stage, so the loop is
continuous-time as in the paper (v(0) = w(0) = 0 then has no effect: the command is a
function of the state). Yang & Kim is stateful (its v is an integrator), so it runs as a
zero-order hold at that rate, v(0) = 0.

Reported per case: |x_e|, |y_e|, |theta_e| at the end (theta_e wrapped to [-pi, pi) for the
report), sliding_time_s = the time from which |s1| and |s2| of the paper's surfaces (28) stay
below 1e-3 until the end (null if they never do; for the baselines computed from (28) with the
wrapped theta_e, their laws being 2 pi-periodic in it), converged = sqrt(x_e^2 + y_e^2) < 1e-3
at the end, final z1 (37), peak |v| and |w|.
"""

import math
from pathlib import Path

import numpy as np
from pydantic import Field

from cpsnav.atomic import write_json_atomic
from cpsnav.config import ConstantScript, RandomScript, ScenarioConfig, load_scenario
from cpsnav.configbase import Strict
from cpsnav.control import (
    KanayamaController,
    SwitchingSMC,
    YangKimSMC,
    surfaces,
    tracking_error,
)
from cpsnav.control.paths import Speeds, script_path
from cpsnav.errors import ConfigError
from cpsnav.model import wrap_angle

SECTION7_DIR = Path(__file__).resolve().parents[2] / "configs" / "paper"
SLIDING_TOL = 1e-3
CONVERGED_TOL = 1e-3
CASES = ("setpoint", "line", "circle", "random")
CONTROLLERS = ("switching_smc", "kanayama", "yang_kim")
Triple = tuple[float, float, float]


class Section7Config(Strict):
    """The Section VII simulations: start poses, gains, the constant cases, the random path."""

    robot_start: Triple = (3.0, -3.0, -1.0)
    reference_start: Triple = (0.0, 0.0, 0.0)
    k1: float = Field(5.0, gt=0)
    k2: float = Field(2.0, gt=0)
    dt_s: float = Field(1e-3, gt=0)
    duration_s: float = Field(20.0, gt=0)
    setpoint: ConstantScript = ConstantScript(v_d=0.0, w_d=0.0)
    line: ConstantScript = ConstantScript(v_d=2.0, w_d=0.0)
    circle: ConstantScript = ConstantScript(v_d=2.0, w_d=1.0)
    random_path_seed: int = Field(7, ge=0)


def section7_files(directory: str | Path = SECTION7_DIR) -> dict[str, Path]:
    """The process-graph scenario of each case: `directory`/section7_<case>.yaml."""
    return {case: Path(directory) / f"section7_{case}.yaml" for case in CASES}


def _shared(config: ScenarioConfig) -> dict[str, object]:
    """The fields the four Section VII scenarios must agree on, by field path."""
    robot, ctrl = config.robot, config.controller
    return {"robot.start": robot.start, "robot.plant_rate_hz": robot.plant_rate_hz,
            "robot.limits.enabled": robot.limits.enabled, "controller.k1": ctrl.k1,
            "controller.k2": ctrl.k2, "controller.reference_start": ctrl.reference_start,
            "run.duration_s": config.run.duration_s}


def load_section7(directory: str | Path = SECTION7_DIR) -> Section7Config:
    """The set-up of the four cases from their scenarios (section7_files): robot and
    reference start, gains, duration, dt = 1 / robot.plant_rate_hz and each case's scripted
    guidance. ConfigError naming the file, field path and value when a file is invalid,
    when the files disagree, or when the robot has actuator limits (the ODE has none)."""
    files = section7_files(directory)
    configs = {case: load_scenario(path) for case, path in files.items()}
    first = _shared(configs["setpoint"])
    for case, config in configs.items():
        for field, value in _shared(config).items():
            if value != first[field]:
                raise ConfigError(f"{files[case]}: {field}: differs from "
                                  f"{files['setpoint'].name} (value: {value!r})")
        script, kind = config.guidance.script, "random" if case == "random" else "constant"
        if script is None or script.kind != kind:
            raise ConfigError(f"{files[case]}: guidance.script: the {case} case needs a "
                              f"{kind} script (value: {script!r})")
    if first["robot.limits.enabled"]:
        raise ConfigError(f"{files['setpoint']}: robot.limits.enabled: the continuous-time "
                          "reproduction has no actuator limits (value: True)")
    robot = first["robot.start"]
    ref = first["controller.reference_start"] or robot
    return Section7Config(
        robot_start=(robot.x, robot.y, robot.theta), reference_start=(ref.x, ref.y, ref.theta),
        k1=first["controller.k1"], k2=first["controller.k2"],
        dt_s=1.0 / first["robot.plant_rate_hz"], duration_s=first["run.duration_s"],
        setpoint=configs["setpoint"].guidance.script, line=configs["line"].guidance.script,
        circle=configs["circle"].guidance.script,
        random_path_seed=configs["random"].guidance.script.seed,
    )


def case_speeds(case: str, setup: Section7Config) -> Speeds:
    if case == "random":
        return script_path(RandomScript(seed=setup.random_path_seed))
    return script_path(getattr(setup, case))


def make(name: str, setup: Section7Config) -> SwitchingSMC | KanayamaController | YangKimSMC:
    if name == "switching_smc":
        return SwitchingSMC(setup.k1, setup.k2)
    if name == "kanayama":
        return KanayamaController()
    return YangKimSMC(period_s=setup.dt_s)


def _deriv(state: tuple, v: float, w: float, vd: float, wd: float) -> tuple:
    _, _, th, _, _, thd = state
    return (v * math.cos(th), v * math.sin(th), w, vd * math.cos(thd), vd * math.sin(thd), wd)


def _axpy(state: tuple, k: tuple, h: float) -> tuple:
    return tuple(s + h * d for s, d in zip(state, k, strict=True))


def simulate(name: str, case: str, setup: Section7Config) -> dict:
    """One run; returns the sampled signals as numpy arrays (one sample per step)."""
    ctrl, speeds = make(name, setup), case_speeds(case, setup)
    dt = setup.dt_s
    n = int(round(setup.duration_s / dt))
    state = (*setup.robot_start, *setup.reference_start)
    log = np.empty((n + 1, 9))  # t, x, y, th, xd, yd, thd, and the (v, w) applied from t

    def law(t: float, s: tuple) -> tuple[float, float, float, float]:
        vd, wd, _ = speeds(t)
        v, w = ctrl.command(*tracking_error(s[:3], s[3:]), vd, wd)
        return v, w, vd, wd

    def rhs(t: float, s: tuple, held: tuple[float, float] | None) -> tuple:
        """(1) and (24): the law inside every stage, or the held (v, w) of a stateful law."""
        if held is None:
            return _deriv(s, *law(t, s))
        return _deriv(s, *held, *speeds(t)[:2])

    for i in range(n + 1):
        t = i * dt
        if ctrl.memoryless:
            v, w, vd, wd = law(t, state)
            held = None
        else:
            vd, wd, vd_dot = speeds(t)
            v, w = ctrl.command(*tracking_error(state[:3], state[3:]), vd, wd, vd_dot)
            held = (v, w)
        log[i] = (t, *state, v, w)
        if i == n:
            break
        if not all(map(math.isfinite, (v, w))):
            log = log[: i + 1]
            break
        k1 = rhs(t, state, held)
        k2 = rhs(t + dt / 2, _axpy(state, k1, dt / 2), held)
        k3 = rhs(t + dt / 2, _axpy(state, k2, dt / 2), held)
        k4 = rhs(t + dt, _axpy(state, k3, dt), held)
        state = tuple(
            s + dt / 6.0 * (a + 2 * b + 2 * c + d)
            for s, a, b, c, d in zip(state, k1, k2, k3, k4, strict=True)
        )
    return _signals(name, log)


def _signals(name: str, log: np.ndarray) -> dict:
    t, x, y, th, xd, yd, thd, v, w = log.T
    c, s = np.cos(th), np.sin(th)
    xe = c * (x - xd) + s * (y - yd)  # (25)
    ye = -s * (x - xd) + c * (y - yd)
    te_raw = th - thd
    te = wrap_angle(te_raw)
    s1, s2 = surfaces(xe, ye, te_raw if name == "switching_smc" else te)  # (28)
    return dict(t=t, x=x, y=y, xd=xd, yd=yd, xe=xe, ye=ye, te=te, s1=s1, s2=s2, v=v, w=w)


def sliding_time(t: np.ndarray, s1: np.ndarray, s2: np.ndarray, tol: float = SLIDING_TOL):
    """Time from which |s1| and |s2| stay below `tol` until the end; None if they never do."""
    outside = np.flatnonzero(np.maximum(np.abs(s1), np.abs(s2)) >= tol)
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == t.size - 1:
        return None
    return float(t[outside[-1] + 1])


def summarise(sig: dict, duration_s: float) -> dict:
    xe, ye = float(sig["xe"][-1]), float(sig["ye"][-1])
    finished = bool(abs(sig["t"][-1] - duration_s) < 1e-9)
    return {
        "final_xe": abs(xe),
        "final_ye": abs(ye),
        "final_te": abs(wrap_angle(float(sig["te"][-1]))),
        "final_z1": xe + ye,  # (37)
        "sliding_time_s": sliding_time(sig["t"], sig["s1"], sig["s2"]),
        "converged": bool(finished and math.hypot(xe, ye) < CONVERGED_TOL),
        "diverged": not finished,
        "peak_abs_v": float(np.max(np.abs(sig["v"]))),
        "peak_abs_w": float(np.max(np.abs(sig["w"]))),
    }


def plot_case(sig: dict, title: str, path: Path) -> None:
    """Fig. 13-16 style: (a) trajectory (b) errors (c) surfaces (d) v (e) w."""
    from cpsnav.plotting import plt, save_figure

    fig, ax = plt.subplots(1, 5, figsize=(22, 4))
    ax[0].plot(sig["x"], sig["y"], "b-", lw=2.5, alpha=0.6, label="robot")
    ax[0].plot(sig["xd"], sig["yd"], "k--", lw=1.2, label="reference")
    ax[0].plot(sig["x"][0], sig["y"][0], "bo", sig["xd"][0], sig["yd"][0], "ko")
    ax[0].set(xlabel="x (m)", ylabel="y (m)", title="(a) trajectory")
    ax[0].axis("equal")
    ax[0].legend()
    t = sig["t"]
    for key, label in (("xe", "x_e (m)"), ("ye", "y_e (m)"), ("te", "theta_e (rad)")):
        ax[1].plot(t, sig[key], label=label)
    ax[1].set(xlabel="t (s)", title="(b) errors (25)")
    ax[1].legend()
    ax[2].plot(t, sig["s1"], label="s1")
    ax[2].plot(t, sig["s2"], label="s2")
    ax[2].set(xlabel="t (s)", title="(c) surfaces (28)")
    ax[2].legend()
    ax[3].plot(t, sig["v"])
    ax[3].set(xlabel="t (s)", ylabel="v (m/s)", title="(d) linear velocity")
    ax[4].plot(t, sig["w"])
    ax[4].set(xlabel="t (s)", ylabel="w (rad/s)", title="(e) angular velocity")
    for a in ax:
        a.grid(True, alpha=0.3)
    fig.suptitle(title)
    save_figure(fig, path)


def run(out_dir: Path, setup: Section7Config | None = None) -> dict:
    """Simulate every controller on every case; write paper_sim.json and one PNG per run."""
    setup = setup or load_section7()
    duration_s = setup.duration_s
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    table: dict = {}
    for name in CONTROLLERS:
        table[name] = {}
        for case in CASES:
            sig = simulate(name, case, setup)
            table[name][case] = summarise(sig, duration_s)
            plot_case(sig, f"{name}: {case}", out_dir / f"sim_{name}_{case}.png")
    write_json_atomic(out_dir / "paper_sim.json", table)
    return table
