"""The loop a robot sees: quantized encoders, a differentiated and filtered velocity, a computation delay,
saturated drives, unmodelled Coulomb friction and torque ripple, and sensor noise.

`loop.simulate` runs the ideal sampled loop (exact q and qd at every sample, the torque applied at
once, unlimited, the plant's friction exactly the model's). Here, at each sample t_k = k T_s:

1. the encoder reads q_m = c round((q + n_k) / c): c is one count (2 pi / counts per revolution,
   1 / counts per metre for a prismatic joint), n_k Gaussian sensor noise of `noise` counts
   standard deviation from a seeded generator (the same seed, the same run);
2. the velocity is the encoder's backward difference (q_m,k - q_m,k-1) / T_s through a first-order
   low-pass filter y_k = a y_k-1 + (1 - a) u_k, a = exp(-2 pi f_c T_s): the pole of
   1 / (1 + s / (2 pi f_c)) sampled at T_s, unit gain at DC, no sample of delay (an exponential
   moving average, as a drive runs it); with the difference's half sample its phase is the
   continuous filter's, -atan(f / f_c), to second order in 2 pi f T_s (tests/test_realistic.py);
   a controller generated with --velocity-filter does this itself (P_step_encoder, `generator.drive`): given it
   as `drive`, the loop hands it q_m alone;
3. the law computes tau_k from (q_m, qd_m) and the drive clamps it to +-`limits.effort` of the
   robot file (no clamp on a joint without one);
4. tau_k is applied from t_k + d to t_k+1 + d (d the computation delay, default one sample: the
   torque computed from sample k acts over [t_k+1, t_k+2)); before the first one arrives the
   drive gives zero;
5. the plant (`plant.Plant`, RK4) gets tau (1 + r sin(2 pi q / P)) - F_c sign(qd): ripple of
   the motor's torque constant, `ripple` of the command at a period P of joint travel, and Coulomb
   friction F_c = `coulomb` x each joint's peak torque of the exact model along the trajectory (the
   scale `--budget` uses), which no law here models.

The defaults and why (`Imperfections`): 2^18 counts per revolution (an 18-bit absolute encoder, the
issue's figure) and 1e6 per metre (a 1 um linear scale); one count of noise (the jitter of an
interpolated encoder's last bit); f_c = 1 / (10 T_s), see DEFAULT_CUTOFF_SAMPLES; one sample of
delay (the torque of sample k goes out at the next interrupt, as a drive with a fixed output
instant does); Coulomb friction 5 % of the peak torque: what is left unmodelled after a friction
compensation (uncompensated it is larger: the Robotics Toolbox's PUMA 560, from Corke &
Armstrong-Helouvry 1994, has motor Coulomb torques that the gear ratios make 26, 11 and 6 N m at
joints 1-3; `--coulomb` raises it); ripple 2 % at a 10 degree (10 mm) period (servo motors' data
sheets give 1-5 %; the period a direct-drive motor's, low enough for the loop to feel it).

The Coulomb term is F_c sign(qd) as it stands, inside the RK4 step: where qd changes sign within a
step the four stages see both signs, so the step applies a convex combination of +-F_c (a Filippov
solution's friction, no stiffness: a smoothing tanh(qd / v) makes RK4 unstable for v below about
F_c h (D^-1)_ii / 2.8, and above it acts as a damper F_c / v that on the shipped arms is several times
the law's own K and makes the arm creep instead of stick). A joint whose other torques stay below F_c then dithers about
qd = 0 by some F_c (D^-1)_ii h instead of sticking exactly; on the linear test case it stops at the
edge of the stiction band |q_e| <= F_c / k_p and stays there (tests/test_realistic.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from generator.control.sensing import CUTOFF_SAMPLES, Sensing, split
from generator.errors import InputError

from .loop import ClosedLoop, reference
from .plant import Plant

COUNTS_PER_REV = 2**18  # an 18-bit absolute encoder (the default)
COUNTS_PER_METRE = 1e6  # a 1 um linear scale, for prismatic joints
# f_c = 1 / (10 T_s): the designed loop's fastest mode is REACH / T_s = 0.2 / T_s rad/s
# (generator.control.design), where the filter's phase lag is atan(0.2 / (2 pi 0.1)) = 17.7 degrees at
# any T_s; of the differentiated encoder's white count noise it passes (1 - a)^2 / (1 + a) of the
# variance (a = exp(-2 pi / 10) = 0.53: 14 %), so the noise's RMS in qd falls to 38 %
DEFAULT_CUTOFF_SAMPLES = CUTOFF_SAMPLES  # generator.control.sensing's: the chain the gain design assumes by default
COULOMB = 0.05  # share of each joint's peak torque along the trajectory
RIPPLE = 0.02  # share of the commanded torque
RIPPLE_PERIOD = (2.0 * math.pi / 36.0, 0.01)  # rad (revolute), m (prismatic) of joint travel per ripple period
NOISE = 1.0  # counts, standard deviation
VELOCITY = ("filtered", "difference", "exact")


@dataclass(frozen=True)
class Imperfections:
    """What the realistic loop adds to the ideal one (see the module docstring); every default realistic.

    counts_per_rev, counts_per_metre: encoder counts (> 0) per revolution of a revolute joint and per metre
        of a prismatic one; None reads q exactly.
    velocity: "filtered" (the differentiated encoder through the first-order filter at `cutoff` Hz, default
        1 / (10 T_s)), "difference" (the raw backward difference) or "exact" (the true qd).
    delay: s from a sample to the torque computed from it acting, in [0, T_s]; None is one sample, T_s.
    coulomb: F_c as a share (>= 0) of each joint's peak exact torque along the trajectory.
    ripple: the torque ripple's amplitude as a share (>= 0, < 1) of the command; ripple_period (rad, m).
    noise: standard deviation (>= 0) of the sensor noise in counts (of the default encoder when q is read
        exactly).
    saturation: clamp the command to the robot file's `limits.effort` (joints without one are not clamped).
    seed: the noise generator's seed.
    """

    counts_per_rev: float | None = COUNTS_PER_REV
    counts_per_metre: float | None = COUNTS_PER_METRE
    velocity: str = "filtered"
    cutoff: float | None = None
    delay: float | None = None
    coulomb: float = COULOMB
    ripple: float = RIPPLE
    ripple_period: tuple[float, float] = RIPPLE_PERIOD
    noise: float = NOISE
    saturation: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        src = "realistic loop"
        for name, flag in (("counts_per_rev", "--counts-per-rev"), ("counts_per_metre", "--counts-per-metre")):
            v = getattr(self, name)
            if v is not None and not _finite(v, lambda x: x > 0):
                raise InputError(src, flag, v, "a positive number of encoder counts (or off)")
        if self.velocity not in VELOCITY:
            raise InputError(src, "velocity", self.velocity, " or ".join(VELOCITY))
        if self.cutoff is not None and not _finite(self.cutoff, lambda x: x > 0):
            raise InputError(src, "--velocity-filter", self.cutoff, "a cutoff frequency > 0 in Hz")
        if self.delay is not None and not _finite(self.delay, lambda x: x >= 0):
            raise InputError(src, "--delay", self.delay, "a computation delay >= 0 in s, at most one sample period")
        for name in ("coulomb", "noise"):
            if not _finite(getattr(self, name), lambda x: x >= 0):
                raise InputError(src, f"--{name}", getattr(self, name), "a number >= 0")
        if not _finite(self.ripple, lambda x: 0 <= x < 1):
            raise InputError(src, "--ripple", self.ripple, "a share of the commanded torque in [0, 1)")
        if len(self.ripple_period) != 2 or not all(_finite(p, lambda x: x > 0) for p in self.ripple_period):
            raise InputError(src, "ripple_period", self.ripple_period, "(rad, m): two positive periods of joint travel")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise InputError(src, "--seed", self.seed, "an integer >= 0")

    @classmethod
    def ideal(cls) -> "Imperfections":
        """Nothing added: the loop of `loop.simulate` (a test of this module runs both)."""
        return cls(None, None, "exact", None, 0.0, 0.0, 0.0, RIPPLE_PERIOD, 0.0, False)

    def at(self, Ts: float) -> "Imperfections":
        """The same with the defaults that depend on T_s (s) filled in and the delay checked against it."""
        d = Ts if self.delay is None else self.delay
        if d > Ts * (1 + 1e-12):
            raise InputError("realistic loop", "--delay", d, f"a computation delay >= 0 in s, at most one sample period "
                             f"(T_s = {Ts:g} s): a step that takes longer misses its deadline")
        return replace(self, delay=d, cutoff=self.cutoff if self.cutoff is not None else 1.0 / (DEFAULT_CUTOFF_SAMPLES * Ts))

    def sensing(self) -> Sensing:
        """The measurement chain of this loop (delay and velocity; quantization and noise are not linear)."""
        return Sensing(self.delay, self.velocity, self.cutoff)

    def describe(self, robot) -> list[str]:
        """What this loop adds, line by line, for the reports (the T_s-dependent defaults filled in: `at`)."""
        res = "q read exactly" if self.counts_per_rev is None and self.counts_per_metre is None else (
            f"encoder {self.counts_per_rev:g} counts/rev" + (f", {self.counts_per_metre:g} counts/m (prismatic)"
                                                              if robot.n and not robot.revolute.all() else ""))
        vel = {"exact": "qd read exactly", "difference": "qd the encoder's backward difference",
               "filtered": f"qd the encoder's difference through a first-order filter at {self.cutoff:g} Hz"}[self.velocity]
        lim = robot.effort_limits
        if not self.saturation:
            sat = "no torque saturation (off)"
        elif np.isfinite(lim).any():
            sat = "torque saturation at " + ", ".join("-" if not np.isfinite(v) else f"{v:g}" for v in lim) + " N m (limits.effort)"
        else:
            sat = "no torque saturation: the robot file gives no limits.effort"
        return [f"{res}; noise {self.noise:g} count{'' if self.noise == 1 else 's'} RMS (seed {self.seed}); {vel}",
                f"computation delay {self.delay * 1e3:g} ms; {sat}",
                f"plant: Coulomb friction {self.coulomb:g} x peak torque, torque ripple {self.ripple:g} of the command "
                f"(period {math.degrees(self.ripple_period[0]):g} deg)"]


def _finite(v, ok) -> bool:
    return (isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)
            and bool(ok(float(v))))


def count_size(robot, imp: Imperfections) -> np.ndarray:
    """(n,) one encoder count per joint (rad or m); 0 where q is read exactly."""
    rev = robot.revolute
    per_rev = imp.counts_per_rev
    per_m = imp.counts_per_metre
    return np.where(rev, 0.0 if per_rev is None else 2.0 * math.pi / per_rev, 0.0 if per_m is None else 1.0 / per_m)


def noise_std(robot, imp: Imperfections) -> np.ndarray:
    """(n,) the sensor noise's standard deviation (rad or m): `noise` counts (of the default encoder where
    q is read exactly)."""
    c = count_size(robot, imp)
    default = np.where(robot.revolute, 2.0 * math.pi / COUNTS_PER_REV, 1.0 / COUNTS_PER_METRE)
    return imp.noise * np.where(c > 0, c, default)


class Encoder:
    """The measurement side: `read(q, qd) -> (q_m, qd_m)` once per sample (see the module docstring, 1 and 2)."""

    def __init__(self, count: np.ndarray, noise: np.ndarray, velocity: str, cutoff: float | None, Ts: float, seed: int) -> None:
        self.count, self.noise, self.velocity, self.Ts = np.asarray(count, float), np.asarray(noise, float), velocity, float(Ts)
        self.a = 0.0 if velocity == "difference" else math.exp(-2.0 * math.pi * cutoff * Ts) if velocity == "filtered" else 0.0
        self.rng = np.random.default_rng(seed)
        self.prev = None
        self.y = None

    def quantize(self, q: np.ndarray) -> np.ndarray:
        c = self.count
        return np.where(c > 0, np.round(q / np.where(c > 0, c, 1.0)) * c, q)

    def position(self, q: np.ndarray) -> np.ndarray:
        noisy = q + self.noise * self.rng.standard_normal(len(q)) if self.noise.any() else q
        return self.quantize(noisy)

    def start(self, q0: np.ndarray, qd0: np.ndarray) -> None:
        """The drive has been reading before t = 0 with the arm in its initial state: the last count as it was one
        sample earlier, the filter settled at qd0."""
        self.prev = self.quantize(np.asarray(q0, float) - np.asarray(qd0, float) * self.Ts)
        self.y = np.array(qd0, dtype=float)

    def read(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        qm = self.position(np.asarray(q, float))
        if self.velocity == "exact":
            return qm, np.array(qd, dtype=float)
        u = (qm - self.prev) / self.Ts
        self.prev = qm
        self.y = self.a * self.y + (1.0 - self.a) * u
        return qm, self.y.copy()


def peak_torques(m, trajectory, samples: int = 201) -> np.ndarray:
    """(n,) max_t |tau_i| of the exact model along the trajectory (N m, N)."""
    t = np.linspace(0.0, float(trajectory.tf), samples)
    q, qd, qdd = trajectory.sample(t)
    return np.abs(m.tau(q, qd, qdd)).max(axis=0)


def coulomb_levels(m, trajectory, imp: Imperfections, samples: int = 201) -> np.ndarray:
    """F_c (n,): the plant's Coulomb friction, `coulomb` x each joint's peak exact torque along the trajectory."""
    return imp.coulomb * peak_torques(m, trajectory, samples)


def plant(m, trajectory, imp: Imperfections, payload: float = 1.0) -> Plant:
    """The arm with the realistic loop's unmodelled Coulomb friction and torque ripple (module docstring, 5)."""
    n = m.n
    Fc = coulomb_levels(m, trajectory, imp)
    period = np.where(m.robot.revolute, imp.ripple_period[0], imp.ripple_period[1])
    if not Fc.any() and imp.ripple == 0:
        return Plant(m, payload)

    def actuation(x: ca.SX, tau: ca.SX) -> ca.SX:
        q, qd = x[:n], x[n:]
        out = []
        for i in range(n):
            ti = tau[i] * (1.0 + imp.ripple * ca.sin(2.0 * math.pi / float(period[i]) * q[i])) if imp.ripple else tau[i]
            out.append(ti - float(Fc[i]) * ca.sign(qd[i]) if Fc[i] > 0 else ti)
        return ca.vertcat(*out)

    return Plant(m, payload, actuation)


@dataclass
class RealisticLoop(ClosedLoop):
    """A ClosedLoop (true q, qd at the samples; tau the drive's clamped command, applied `delay` later) and what
    the controller saw and asked for: q_m, qd_m (N, n), the law's unclamped torque raw (N, n), saturated (N, n)."""

    qm: np.ndarray = None
    qdm: np.ndarray = None
    raw: np.ndarray = None
    saturated: np.ndarray = None
    Ts: float = 0.0

    @property
    def saturation_time(self) -> float:
        """s during which at least one joint's command was clamped (samples x T_s)."""
        return float(self.saturated.any(axis=1).sum() * self.Ts) if len(self.t) else 0.0


def _advance(p: Plant, x: np.ndarray, tau: np.ndarray, span: float, h: float) -> np.ndarray:
    steps = max(1, int(math.ceil(span / h - 1e-9)))
    return p.advance(x, tau, span / steps, steps)


def simulate(p: Plant, step, trajectory, imp: Imperfections, t_final: float | None = None, Ts: float = 0.01,
             h: float = 0.001, qe0=0.2, qde0=0.0, state=None, limit: float = 1e3, drive=None,
             clamped=None) -> RealisticLoop:
    """Run the realistic loop (module docstring) from q(0) = q_r(0) + qe0, qd(0) = qd_r(0) + qde0 to t_final (s).

    `p` is the plant (`plant(...)` for Coulomb friction and ripple, or any `Plant`); `step(state, q, qd, qr, qdr,
    qddr) -> tau` the law or the compiled C. The delay may here exceed T_s (whole samples plus a rest: the margin
    search goes past one sample); `Imperfections.at` refuses that for a user's loop. Stops early (diverged)
    when |q_e| exceeds `limit` rad or anything becomes non-finite.

    drive: a controller that differentiates and filters the encoder itself (a `cbuild.CController` generated
    with --velocity-filter): it gets q_m alone (`step_encoder`), its filter's memory set at the start to the
    encoder's as `Encoder.start` sets it (`encoder_start`), and its estimate is recorded as qd_m; `step` is then
    not called. Its filter must be the loop's (imp's velocity and cutoff give its a). clamped: `clamped(state)
    -> (n,) bool`, the joints the controller clamped itself on this step (`CController.torque_saturated`), counted
    as saturated with those the drive clamps (a command the C clamped to the limit is within it for the drive).
    """
    if imp.delay is None or (imp.velocity == "filtered" and imp.cutoff is None):
        imp = imp.at(Ts)
    t_final = float(trajectory.tf if t_final is None else t_final)
    n = p.n
    robot = p.model.robot
    lim = robot.effort_limits if imp.saturation else np.full(n, np.inf)
    whole, rest = split(imp.delay, Ts)
    enc = Encoder(count_size(robot, imp), noise_std(robot, imp), imp.velocity, imp.cutoff, Ts, imp.seed)
    count = int(round(t_final / Ts)) + 1
    t = np.arange(count) * Ts
    keys = ("q", "qd", "qr", "qdr", "qddr", "tau", "qm", "qdm", "raw")
    out = {k: np.full((count, n), np.nan) for k in keys}
    sat = np.zeros((count, n), dtype=bool)
    qr, qdr, _ = reference(trajectory, 0.0)
    x = np.concatenate([qr + qe0, qdr + qde0])
    enc.start(x[:n], x[n:])
    if drive is not None:
        if imp.velocity == "exact" or drive.encoder_a != enc.a:
            raise ValueError(f"realistic.simulate: the controller filters with a = {drive.encoder_a!r}, the loop asks for "
                             f"{imp.velocity} velocity (a = {enc.a!r})")
        drive.encoder_start(state, enc.prev, enc.y)
    zero = np.zeros(n)
    commands: list[np.ndarray] = []
    diverged, last = False, count
    for k in range(count):
        qr, qdr, qddr = reference(trajectory, t[k])
        q, qd = x[:n], x[n:]
        if not np.all(np.isfinite(x)) or np.abs(q - qr).max() > limit:
            diverged, last = True, k
            break
        if drive is None:
            qm, qdm = enc.read(q, qd)
            raw = np.asarray(step(state, qm, qdm, qr, qdr, qddr), dtype=float)
        else:  # the noise drawn as enc.read draws it: the same seed, the same readings
            qm = enc.position(np.asarray(q, float))
            raw = np.asarray(drive.step_encoder(state, qm, qr, qdr, qddr), dtype=float)
            qdm = drive.velocity(state)
        tau = np.clip(raw, -lim, lim)
        sat[k] = np.abs(raw) > lim
        if clamped is not None:
            sat[k] |= np.asarray(clamped(state), dtype=bool)
        for key, val in zip(keys, (q, qd, qr, qdr, qddr, tau, qm, qdm, raw)):
            out[key][k] = val
        if not np.all(np.isfinite(raw)):
            diverged, last = True, k + 1
            break
        commands.append(tau)
        if k + 1 < count:
            # over [t_k, t_k+1): the command of sample k - whole - 1 until t_k + rest, then that of k - whole
            late, now = k - whole - 1, k - whole
            if rest > 0:
                x = _advance(p, x, commands[late] if late >= 0 else zero, rest, h)
            x = _advance(p, x, commands[now] if now >= 0 else zero, Ts - rest, h)
    sl = slice(0, last)
    return RealisticLoop(t[sl], *(out[k][sl] for k in ("q", "qd", "qr", "qdr", "qddr", "tau")), [], diverged,
                         out["qm"][sl], out["qdm"][sl], out["raw"][sl], sat[sl], float(Ts))
