"""docs/realistic-loop.md's figures: each imperfection of the realistic loop alone, then all of them, on the
shipped arms with gains designed for T_s = 2 ms (generator.control.design, settle 1 s), the exact law; the
same for bartoszewicz3's robust law.

    python benchmarks/realistic_loop.py            # rewrites the blocks imperfections, band, robust, chain, integral of docs/realistic-loop.md
    python benchmarks/realistic_loop.py --no-write # prints it

`robot_rows(name)` and `band_row(name)` are what tests/test_docs.py recomputes for planar2 and compares
with the page. Every
run starts from 0.2 rad on every joint and lasts t_f + 1 s (firmware_sim.realistic_report); the rows are
deterministic (the noise is seeded), so the page holds no timing.
"""
from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import generator  # noqa: E402
import numpy as np  # noqa: E402
from benchmarks.docgen import blocks_main, fmt  # noqa: E402
from firmware_sim import realistic_report as RR  # noqa: E402
from firmware_sim.loop import reference  # noqa: E402
from firmware_sim.realistic import Imperfections, coulomb_levels  # noqa: E402
from firmware_sim.runs import summarize  # noqa: E402
from generator.control.design import design  # noqa: E402
from generator.control.factory import default_zeta, make_law  # noqa: E402

TS = 0.002
ROBOTS = ("planar2", "bartoszewicz3", "puma560", "ur5")
NONE = Imperfections.ideal()
D = Imperfections()  # the defaults
CASES = (
    ("ideal loop", NONE),
    (f"encoder {D.counts_per_rev:g} counts/rev, q only (qd exact)", replace(NONE, counts_per_rev=D.counts_per_rev,
                                                                         counts_per_metre=D.counts_per_metre)),
    ("encoder, qd its raw difference", replace(NONE, counts_per_rev=D.counts_per_rev, counts_per_metre=D.counts_per_metre,
                                               velocity="difference")),
    ("encoder, qd filtered at 1 / (10 T_s) = 50 Hz", replace(NONE, counts_per_rev=D.counts_per_rev,
                                                             counts_per_metre=D.counts_per_metre, velocity="filtered")),
    (f"sensor noise {D.noise:g} count RMS (q, qd exact otherwise)", replace(NONE, noise=D.noise)),
    ("one sample of delay", replace(NONE, delay=TS)),
    ("saturation at limits.effort", replace(NONE, saturation=True)),
    (f"Coulomb friction {D.coulomb:g} x peak torque", replace(NONE, coulomb=D.coulomb)),
    (f"torque ripple {D.ripple:g} of the command", replace(NONE, ripple=D.ripple)),
    ("all of them (the defaults)", D),
)


# the robust law's pair that no single imperfection shows: the filter's lag and the delay together
PAIR = ("encoder, qd filtered, and one sample of delay", replace(NONE, counts_per_rev=D.counts_per_rev,
                                                                  counts_per_metre=D.counts_per_metre, velocity="filtered",
                                                                  delay=TS))


def robot_rows(name: str, law_name: str = "exact", cases=CASES) -> list[str]:
    """The table rows of one robot: each case's RMS q_e, max |q_e| over the last second, chattering, saturation."""
    m = generator.exact_model(name)
    traj = generator.load_trajectory(generator.default_trajectory(name), m.robot)
    g = design(m, traj, TS).gains
    law = make_law(law_name, m, g, traj, None if law_name == "exact" else default_zeta(m))
    rows = []
    for label, imp in cases:
        r = RR.report(m, law, law_name, g, traj, imp)
        s = r.summary
        limited = bool(sum(v != float("inf") for v in r.limits)) and imp.saturation
        sat = fmt(r.saturation_time) + " s" if limited else "-"
        figures = ("diverged | - | -" if s.diverged else
                   f"{fmt(s.rms_error)} | {fmt(s.max_error_final_second)} | {fmt(s.chattering)}")
        rows.append(f"| {name} | {label} | {figures} | {sat} |")
    return rows


def static_stiffness(m, law, traj) -> np.ndarray:
    """S (n, n): minus the derivative of tau - G(q) of the law at rest at the trajectory's end (central differences,
    step 1e-6 rad): at rest the law is the spring tau = G(q) - S q_e about q_r."""
    qr, qdr, qddr = reference(traj, float(traj.tf) + 1.0)
    zero = np.zeros((1, m.n))

    def held(q):
        return law.step(law.initial_state(), q, np.zeros(m.n), qr, qdr, qddr) - m.tau(q[None], zero, zero)[0]

    return -np.array([(held(qr + e) - held(qr - e)) / 2e-6 for e in 1e-6 * np.eye(m.n)]).T


def band_row(name: str) -> str:
    """One robot's stiction band for the paper's law, without integral action: the largest |S^-1| F_c over the
    joints, and how close S is to P_qq."""
    m = generator.exact_model(name)
    traj = generator.load_trajectory(generator.default_trajectory(name), m.robot)
    g = design(m, traj, TS, integral=False).gains
    law = make_law("exact", m, g, traj)
    S = static_stiffness(m, law, traj)
    Fc = coulomb_levels(m, traj, D)
    band = np.abs(np.linalg.inv(S)) @ Fc
    rel = float(np.abs(S - g.Pqq).max() / np.abs(g.Pqq).max())
    return (f"| {name} | {', '.join(fmt(v) for v in Fc)} | {fmt(float(band.max()))} | {fmt(rel, 2)} |")


def band_block(names=ROBOTS) -> str:
    head = ["| robot | F_c per joint (N m) | largest \\|S⁻¹\\| F_c (rad) | max \\|S − P_qq\\| / max \\|P_qq\\| |",
            "|---|---|---|---|"]
    return "\n".join(head + [band_row(name) for name in names]) + "\n"


def block(names=ROBOTS) -> str:
    head = ["| robot | loop | RMS q_e (rad) | max \\|q_e\\| last second (rad) | chattering (N m/s) | saturated |",
            "|---|---|---|---|---|---|"]
    return "\n".join(head + [row for name in names for row in robot_rows(name)]) + "\n"


def robust_block() -> str:
    """bartoszewicz3's robust law (the demo's zeta, no boundary layer) on the same loops, and the pair."""
    head = ["| robot | loop | RMS q_e (rad) | max \\|q_e\\| last second (rad) | chattering (N m/s) | saturated |",
            "|---|---|---|---|---|---|"]
    cases = CASES[:-1] + (PAIR, CASES[-1])
    return "\n".join(head + robot_rows("bartoszewicz3", "robust", cases)) + "\n"


def chain_block() -> str:
    """bartoszewicz3's robust law (zeta 2, the demo's) at 2 ms on gains designed for the ideal loop and for the default
    measurement chain (generator.control.sensing): the sampled-data check on the ideal loop and through the chain, and
    the realistic loop with every default imperfection from 0.2 rad with the 1.2x payload (the demo's run)."""
    from firmware_sim import sampled
    from firmware_sim.plant import Plant
    from generator.control.sensing import IDEAL, Sensing, share

    m = generator.exact_model("bartoszewicz3")
    traj = generator.load_trajectory("bartoszewicz3_default", m.robot)
    chain = Sensing().at(TS)
    head = [f"The default chain's share of the ideal loop's stability limit: {fmt(share(chain, TS))} "
            f"(`generator.control.sensing.share`, {chain.describe(TS)}).", "",
            "| gains designed for | spectral radius, ideal loop | spectral radius through the chain | "
            "max \\|q_e\\| last second, realistic loop, payload 1x / 1.2x (rad) | chattering, 1x / 1.2x (N m/s) | "
            "max \\|τ\\|, 1x / 1.2x (N m) |", "|---|---|---|---|---|---|"]
    rows = []
    for label, sensing in (("the ideal loop (`--delay 0 --velocity-filter exact`)", IDEAL), ("the default chain", None)):
        g = design(m, traj, TS, law="robust", zeta=2, sensing=sensing).gains
        law = make_law("robust", m, g, traj, 2)
        ideal = sampled.check(Plant(m), law, traj, TS).spectral_radius
        sensed = sampled.check(Plant(m), law, traj, TS, sensing=chain).spectral_radius
        runs = [RR.report(m, law, "robust", g, traj, D, payload).summary for payload in (1.0, 1.2)]

        def both(f) -> str:
            return " / ".join("diverged" if r.diverged else fmt(f(r)) for r in runs)

        rows.append(f"| {label} | {fmt(ideal, 4)} | {fmt(sensed, 4)} | {both(lambda r: r.max_error_final_second)} | "
                    f"{both(lambda r: r.chattering)} | {both(lambda r: r.max_torque)} |")
    return "\n".join(head + rows) + "\n"


def integral_block() -> str:
    """Each robot's exact law, and bartoszewicz3's robust law (zeta 2, the demo's) at 2 and 1 ms, on the designed gains
    without and with integral action (`control.integral`): the sampled-data check through the chain at T_s and at 2 T_s
    (twice the delay), and the realistic loop with every default imperfection from 0.2 rad, payload 1x and 1.2x."""
    from firmware_sim import sampled
    from firmware_sim.plant import Plant, plant_step
    from generator.control.sensing import Sensing

    head = ["| robot | law | T_s (ms) | integral k_i (1/s) | spectral radius at T_s / 2 T_s | "
            "max \\|q_e\\| last second, 1x / 1.2x (rad) | chattering, 1x / 1.2x (N m/s) |", "|---|---|---|---|---|---|---|"]
    cases = [(name, "exact", TS) for name in ROBOTS] + [("bartoszewicz3", "robust", TS), ("bartoszewicz3", "robust", TS / 2)]
    rows = []
    for name, law_name, ts in cases:
        m = generator.exact_model(name)
        traj = generator.load_trajectory(generator.default_trajectory(name), m.robot)
        chain = Sensing().at(ts)
        twice = replace(chain, delay=2.0 * chain.delay)
        for integral in (False, True):
            zeta = None if law_name == "exact" else 2
            d = design(m, traj, ts, law=law_name, zeta=zeta, integral=integral)
            law = make_law(law_name, m, d.gains, traj, zeta)
            at = sampled.check(Plant(m), law, traj, ts, sensing=chain).spectral_radius
            at2 = sampled.check(Plant(m), law, traj, 2 * ts, h=plant_step(2 * ts), sensing=twice).spectral_radius
            runs = [RR.loop(m, law, traj, D.at(ts), ts, payload) for payload in (1.0, 1.2)]
            sums = [summarize(law_name, r, m, d.gains, ts, c) for r, c in zip(runs, (1.0, 1.2))]

            def both(f) -> str:
                return " / ".join("diverged" if r.diverged else fmt(f(r)) for r in sums)

            rows.append(f"| {name} | {law_name} | {fmt(ts * 1e3)} | {fmt(d.integral) if integral else 'none'} | "
                        f"{fmt(at, 4)} / {fmt(at2, 4)} | {both(lambda r: r.max_error_final_second)} | "
                        f"{both(lambda r: r.chattering)} |")
    return "\n".join(head + rows) + "\n"


def main() -> int:
    return blocks_main("realistic-loop.md", {"imperfections": block, "band": band_block, "robust": robust_block,
                                             "chain": chain_block, "integral": integral_block}, __doc__.splitlines()[0])


if __name__ == "__main__":
    sys.exit(main())
