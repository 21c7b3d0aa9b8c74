"""Writes ``docs/reproduction.md``: the thesis's numbers next to torchladar's, with the reasons.

Run ``python -m tools.reproduction [--out docs/reproduction.md] [--experiments DIR]``.

* Chapter 3 (the link budget) is evaluated twice from ``conf/``: with ``budget=thesis``, the
  conventions that reproduce the thesis's printed numbers, and with the physically consistent
  default ``budget=physical``.
* Chapter 5 is rendered from the results of the seven chapter-5 experiments
  (``torchladar/conf/experiment/``, :mod:`torchladar.experiments`): by default the command runs them at
  their default sizes into ``runs/reproduction/<name>/`` (an experiment whose directory already
  holds complete results for the same configuration is not rerun), or ``--experiments DIR``
  reads them from a finished sweep (any ``results.json`` below DIR, e.g. from
  :data:`SWEEP_COMMAND`). Their figures and CSVs are copied to ``docs/figures/<name>.{png,csv}``.

Every number and every quantitative statement in a reason is computed (here, or from the
experiments' results by :mod:`tools.chapter5`), so regenerating the document
re-checks them.

The document is a list of sections (Markdown strings, each starting with a ``## `` heading);
:func:`render` joins them under the introduction.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from torchladar import budget as lb
from torchladar.app import compose
from torchladar.constants import ELECTRON_CHARGE_C
from torchladar.link_budget import LinkBudget
from torchladar.units import ratio_to_db

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = ROOT / "docs" / "reproduction.md"
DEFAULT_RUN_DIR = ROOT / "runs" / "reproduction"
COMMAND = "python -m tools.reproduction"
CHAPTER5_HEADING = "## Chapter 5: simulation experiments"

# The chapter-3 example's received power as the thesis prints it (section 3.3).
THESIS_P_R_W = 0.165e-12


@dataclass(frozen=True)
class Row:
    """One quantity: the thesis's number, torchladar's two conventions, and why they differ.

    ``thesis`` is the number as the thesis prints it (SI units; ``None`` where it prints
    none). ``rel_tol`` is how far the ``budget=thesis`` value may sit from it; ``None`` means
    half a unit in the thesis's last printed digit (so "about -38 dB", printed ``-38``,
    allows 0.5 dB).
    """

    name: str
    unit: str
    thesis: str | None
    compat: float
    physical: float
    reason: str
    rel_tol: float | None = None

    @property
    def thesis_value(self) -> float | None:
        return None if self.thesis is None else float(self.thesis)

    @property
    def tolerance(self) -> float | None:
        """Allowed ``|compat - thesis|`` (absolute, in ``unit``)."""
        if self.thesis is None:
            return None
        if self.rel_tol is not None:
            return self.rel_tol * abs(float(self.thesis))
        mantissa, _, exponent = self.thesis.lower().partition("e")
        decimals = len(mantissa.partition(".")[2])
        return 0.5 * 10.0 ** (int(exponent or 0) - decimals)

    @property
    def difference(self) -> str:
        """Physical vs thesis: dB for dB quantities, else % (and dB for powers and gains)."""
        if self.thesis is None:
            return "-"
        t = float(self.thesis)
        db = self.physical - t if self.unit == "dB" else ratio_to_db(self.physical / t)
        db_text = "0.00 dB" if abs(db) < 0.005 else f"{db:+.2f} dB"
        if self.unit == "dB":
            return db_text
        text = f"{100 * (self.physical / t - 1):+.3g} %"
        return f"{text} ({db_text})" if self.unit in ("", "W", "A^2") else text


def chapter3_rows(pulses: int = 10) -> list[Row]:
    """The chapter-3 example (sections 3.3-3.6) under both conventions."""
    t = LinkBudget.thesis_example("thesis", pulses)
    p = LinkBudget.thesis_example("physical", pulses)

    cfg = compose(["system=thesis_link_budget", "scene=thesis_600km", "budget=thesis"])
    sys_, q_thesis = cfg.system, cfg.budget.electron_charge_c
    d, wl, r = sys_.aperture_diameter_m, sys_.wavelength_m, cfg.scene.range_m

    # G_t: the K_a for which eq. 3-4 (near field) gives the printed gain, and the far-field beam
    # at 1310 nm with K_a = 1, which gives both printed numbers.
    k_a = math.sqrt(4 * math.pi / (7.323e12 * float(lb.beamwidth_sq_rad2(d, r, wl))))
    theta_1310 = lb.beamwidth_sq_rad2(d, r, 1310e-9, 1.0, near_field=False)
    g_1310 = float(lb.transmitter_gain(lb.beam_solid_angle_sr(theta_1310, "theta_squared")))
    a_1310 = float(lb.illuminated_area_m2(r, theta_1310))

    cone_db = ratio_to_db(p.received_power_w / t.received_power_w)  # 4/pi: all of P_t on the spot
    pr_slip = THESIS_P_R_W / t.received_power_w - 1  # the thesis's 0.165 pW vs its own inputs
    pr_slip_db = ratio_to_db(1 + pr_slip)
    i_inc_phys = sys_.responsivity_a_w * p.received_power_w + sys_.dark_current_a
    i_lo = sys_.responsivity_a_w * sys_.lo_power_w
    cr = float(lb.compression_ratio(sys_.chirp_bandwidth_hz, sys_.pulse_length_s))
    brec_t = sys_.receiver_bandwidth_hz * sys_.pulse_length_s
    sideband = float(lb.sideband_fraction(sys_.modulation_index, sys_.modulation))
    own_coh_sig = t.coherent_signal_power_a2 * (1 + pr_slip)  # eq. 3-19 at the printed 0.165 pW
    coh_sig_db = ratio_to_db(p.coherent_signal_power_a2 / t.coherent_signal_power_a2)
    coh_noise_db = ratio_to_db((p.thermal_noise_power_a2 + p.coherent_shot_noise_power_a2)
                               / (t.thermal_noise_power_a2 + t.coherent_shot_noise_power_a2))
    sigma_12db = float(lb.range_accuracy_m(sys_.chirp_bandwidth_hz, 10 ** 1.2))
    rounding = (f"{p.snr_coherent_db + 38:+.2f} dB from the coherent SNR, "
                f"{p.compression_gain_db - 40:+.2f} dB from the thesis's rounded 40 dB")

    return [
        Row("transmitter gain G_t (3-3, 3-4)", "", "7.323e12", t.transmitter_gain, p.transmitter_gain,
            f"The thesis's value needs K_a = {k_a:.5f} in eq. 3-4 (near field), the `budget=thesis` "
            f"setting. Simpler: K_a = 1, the far-field term only and lambda = 1310 nm (not the stated "
            f"1319 nm) give {_fmt(g_1310)} and A_ill = {a_1310:.4g} m^2, both printed numbers to four "
            "figures. The physical default (K_a = 1, near field, cone solid angle pi*theta^2/4) gives a "
            "different G_t, but for an extended Lambertian target the beamwidth cancels from P_r."),
        Row("illuminated area A_ill (3-7)", "m^2", "0.4852", t.illuminated_area_m2, p.illuminated_area_m2,
            "Eq. 3-7 with the same beam as G_t (A_ill = pi^2*R^2/G_t in the thesis's convention), so "
            "consistent with it; the physical beam (K_a = 1, near field) is wider."),
        Row("received power P_r (3-2)", "W", "0.165e-12", t.received_power_w, p.received_power_w,
            f"Eq. 3-3 (4*pi/theta^2) with eq. 3-7's disc puts only pi/4 of P_t on the spot; the "
            f"consistent budget gives P_r = P_t*rho*G_a*A*eta/(pi*R^2), {cone_db:+.2f} dB above the "
            f"thesis's formulas. Also the thesis prints 0.165 pW where its own inputs give "
            f"{t.received_power_w * 1e12:.4g} pW ({100 * pr_slip:+.2f} %): the beam cancels from P_r, so "
            "this is an arithmetic slip; later numbers carry 0.165 pW forward.",
            rel_tol=0.011),
        Row("direct detection: signal power (3-10)", "A^2", "1.33e-26", t.incoherent_signal_power_a2,
            p.incoherent_signal_power_a2,
            f"resp^2*P_r^2: twice the P_r difference in dB ({2 * cone_db:+.2f} dB from the solid "
            f"angle, {-2 * pr_slip_db:+.2f} dB from the thesis's 0.165 pW).", rel_tol=0.022),
        Row("thermal noise P_n-th (3-12)", "A^2", "2.26e-13", t.thermal_noise_power_a2,
            p.thermal_noise_power_a2, "Same in both; the thesis rounds to 3 figures."),
        Row("direct detection: shot noise P_n-sh (3-13)", "A^2", "2.56e-16",
            t.incoherent_shot_noise_power_a2, p.incoherent_shot_noise_power_a2,
            f"The thesis states I_incident = 1 uA (not derived); resp*P_r + I_dark is "
            f"{i_inc_phys * 1e9:.4g} nA, so the physical shot noise is "
            f"{t.incoherent_shot_noise_power_a2 / p.incoherent_shot_noise_power_a2:.4g} times lower "
            "(irrelevant: thermal noise dominates either way)."),
        Row("direct-detection SNR (3-14)", "dB", "-132", t.snr_incoherent_db, p.snr_incoherent_db,
            f"{p.snr_incoherent_db - t.snr_incoherent_db:+.2f} dB from the signal power (the noise is "
            f"thermal in both); the thesis rounds: its own 5.88e-14 is {ratio_to_db(5.88e-14):.2f} dB."),
        Row("coherent: signal power (3-19)", "A^2", "8.10e-17", t.coherent_signal_power_a2,
            p.coherent_signal_power_a2,
            f"Eq. 3-19 uses resp^2*P_r*P_lo, half the mean square of eq. 3-16's IF current "
            f"(2*resp^2*P_r*P_lo): {ratio_to_db(2.0):+.2f} dB; plus {cone_db:+.2f} dB from P_r and "
            f"{ratio_to_db(t.coherent_signal_power_a2 / 8.10e-17):+.2f} dB because the thesis's value "
            f"comes from 0.165 pW (resp^2*P_lo*0.165 pW = {own_coh_sig:.4g} A^2, printed as 8.10e-17).",
            rel_tol=0.013),
        Row("coherent: shot noise (3-13)", "A^2", "2.56e-13", t.coherent_shot_noise_power_a2,
            p.coherent_shot_noise_power_a2,
            f"The thesis's value is 2*q*I*B_rec with I = 1 mA and q = {q_thesis:g} C, where "
            f"resp*P_LO = {i_lo * 1e3:.4g} mA ({ratio_to_db(i_lo / 1e-3):+.2f} dB; CODATA q adds "
            f"{ratio_to_db(ELECTRON_CHARGE_C / q_thesis):+.3f} dB)."),
        Row("coherent SNR (3-19)", "dB", "-38", t.snr_coherent_db, p.snr_coherent_db,
            f"Against `budget=thesis`: signal {coh_sig_db:+.2f} dB, noise {coh_noise_db:+.2f} dB; the "
            f"thesis rounds {t.snr_coherent_db:.2f} dB to -38."),
        Row("compression gain B*T (3-24)", "dB", "40", t.compression_gain_db, p.compression_gain_db,
            f"B*T = {cr:.0f} = {ratio_to_db(cr):.2f} dB in both. The physically derived output SNR of "
            f"a linear stretch receiver (`snr_stretch_db`, below) uses B_rec*T = {brec_t:.0f} and the "
            f"one-sideband fraction {sideband:.4g} instead: {p.snr_stretch_db:.2f} dB (physical)."),
        Row("SNR after pulse compression", "dB", "2", t.snr_coherent_db + t.compression_gain_db,
            p.snr_coherent_db + p.compression_gain_db, f"Coherent SNR plus compression gain: {rounding}."),
        Row("range resolution Delta_R (3-23)", "m", "0.576", t.range_resolution_m, p.range_resolution_m,
            f"c/(2B) = {t.range_resolution_m:.5f} m in both; the thesis truncates it to 0.576.",
            rel_tol=0.001),
        Row("integration gain N (3-25)", "dB", "10", t.integration_gain_db, p.integration_gain_db,
            f"N = {pulses} pulses in both."),
        Row("final SNR (thesis method)", "dB", "12", t.snr_final_db, p.snr_final_db,
            f"Coherent SNR + compression gain + integration gain, which the thesis adds rounded "
            f"(-38 + 40 + 10): {rounding}."),
        Row("range accuracy sigma_R (3-1)", "m", "0.103", t.range_accuracy_m, p.range_accuracy_m,
            f"Eq. 3-1 at the final SNR. At the thesis's rounded 12 dB it gives {sigma_12db * 100:.4g} cm "
            f"(printed 10.3 cm); `budget=thesis` is at {t.snr_final_db:.2f} dB, within the thesis's "
            f"'about 12 dB' (0.5 dB, i.e. 5.9 % in sigma_R); the physical {p.snr_final_db:.2f} dB gives "
            f"{p.range_accuracy_m * 100:.4g} cm.",
            rel_tol=10 ** (0.5 / 20) - 1),
        Row("stretch-receiver output SNR (`snr_stretch_db`)", "dB", None, t.snr_stretch_db, p.snr_stretch_db,
            f"Not in the thesis: coherent SNR * B_rec*T * one-sideband fraction * N "
            f"({ratio_to_db(brec_t):.2f} {ratio_to_db(sideband):+.2f} {ratio_to_db(float(pulses)):+.2f} dB), "
            f"what a linear stretch receiver gets; {p.snr_final_db - p.snr_stretch_db:.2f} dB below the "
            "thesis method's final SNR."),
    ]


def _fmt(x: float, digits: int = 4) -> str:
    return f"{x:#.{digits}g}".rstrip(".").replace("e+", "e")


def _printed(text: str) -> str:
    """The thesis's number with the significant figures it prints."""
    digits = len(text.lower().partition("e")[0].lstrip("-").replace(".", "").lstrip("0"))
    return _fmt(float(text), digits)


def _yaml(v: object) -> str:
    return "null" if v is None else str(v).lower() if isinstance(v, bool) else str(v)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def chapter3_markdown(rows: Sequence[Row]) -> str:
    """The ``## Chapter 3: link budget`` section: the table and the conventions."""
    lines = [
        "## Chapter 3: link budget",
        "",
        "The numerical example of thesis sections 3.3-3.6 (`system=thesis_link_budget`, "
        "`scene=thesis_600km`, 10 pulses), evaluated by `torchladar.link_budget.LinkBudget`. Powers of "
        "electrical signals are current squared into 1 ohm (A^2), as in the thesis (it writes W). "
        "Numbers to 4 significant figures; the thesis column is as printed.",
        "",
        "| quantity | unit | thesis | torchladar `budget=thesis` | torchladar physical (default) "
        "| difference (physical vs thesis) | reason |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        thesis = "-" if r.thesis is None else _printed(r.thesis)
        lines.append(f"| {_cell(r.name)} | {r.unit or '-'} | {thesis} | {_fmt(r.compat)} | "
                     f"{_fmt(r.physical)} | {r.difference} | {_cell(r.reason)} |")

    thesis, physical = compose(["budget=thesis"]).budget, compose([]).budget
    meaning = {
        "aperture_constant": "K_a of eq. 3-4",
        "near_field": "keep the near-field term (D/R)^2 of eq. 3-4",
        "solid_angle": "`cone`: Omega = pi*theta^2/4; `theta_squared`: eq. 3-3 as written",
        "coherent_factor": "2: mean square of eq. 3-16's IF current; 1: eq. 3-19",
        "incoherent_shot_current_a": "shot-noise current of direct detection (null: resp*P_r + I_dark)",
        "coherent_shot_current_a": "shot-noise current of coherent detection (null: resp*(P_lo + P_r) + I_dark)",
        "electron_charge_c": "q (null: CODATA 1.602176634e-19 C)",
    }
    lines += [
        "",
        "### Conventions",
        "",
        "The config group `budget` selects them (`torchladar/conf/budget/physical.yaml`, the default, and "
        "`torchladar/conf/budget/thesis.yaml`):",
        "",
        "| key | `budget=physical` | `budget=thesis` | meaning |",
        "| --- | --- | --- | --- |",
    ]
    for key, text in meaning.items():
        lines.append(f"| `{key}` | {_yaml(physical[key])} | {_yaml(thesis[key])} | {_cell(text)} |")
    lines += [
        "",
        "On the command line: `python -m torchladar budget=thesis` runs with the thesis's conventions "
        "(add `sim.fidelity=budget` for the link budget alone); single keys override either set, "
        "e.g. `python -m torchladar budget.coherent_factor=1`.",
    ]
    return "\n".join(lines) + "\n"


def render(sections: Sequence[str] | None = None) -> str:
    """The whole document: the introduction, then ``sections`` (default: chapter 3)."""
    if sections is None:
        sections = [chapter3_markdown(chapter3_rows())]
    intro = (
        "# Reproduction of the thesis's numbers\n\n"
        "torchladar's values for the numbers the thesis prints, next to the thesis's, with the "
        "reason for every difference. Where the thesis and physics disagree, physics is the "
        "default (`budget=physical`) and `budget=thesis` reproduces the printed numbers.\n\n"
        f"Generated by `{COMMAND}` (writes `docs/reproduction.md`; `--out PATH` writes elsewhere; it runs the "
        "chapter-5 experiments into `runs/reproduction/`, or `--experiments DIR` renders them from a finished "
        "sweep). Do not edit by hand. `tests/test_link_budget.py` checks every chapter-3 number against arithmetic "
        "written out by hand, at the thesis's printed precision; `tests/test_experiments.py` checks the "
        "experiments; `tests/test_reproduction.py` checks that the chapter-3 part of this file is current.\n"
    )
    return "\n".join([intro, *sections])


# ------------------------------------------------------------------------------- chapter 5


def _experiments():
    from tools import chapter5

    return chapter5


SWEEP_COMMAND = ("python -m torchladar -m experiment=noise_tables,lo_snr,integration,mdp_modulation,mdp_nep,mdp_lo,"
                 "range_accuracy hydra.sweep.dir=runs/reproduction")


def load_experiments(directory: Path) -> dict[str, tuple[dict[str, Any], Path]]:
    """``{name: (results.json["experiment"], job directory)}`` for every complete experiment
    result below ``directory`` (the newest where one appears twice)."""
    found: dict[str, tuple[dict, Path, float]] = {}
    for path in Path(directory).rglob("results.json"):
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        exp = data.get("experiment") if isinstance(data, dict) and data.get("complete") is True else None
        name = exp.get("name") if isinstance(exp, dict) else None
        if name in _experiments().EXPERIMENTS:
            mtime = path.stat().st_mtime
            if name not in found or mtime > found[name][2]:
                found[name] = (exp, path.parent, mtime)
    return {k: (v[0], v[1]) for k, v in found.items()}


def run_experiments(directory: Path, names: Sequence[str] | None = None, echo=print) -> None:
    """Run the experiments at their default sizes into ``directory/<name>/`` (resuming)."""
    from torchladar.app import complete_results, run

    for name in names or _experiments().EXPERIMENTS:
        job = Path(directory) / name
        cfg = compose([f"experiment={name}"])
        done = next((p.parent for p in sorted(Path(directory).rglob("results.json"))
                     if complete_results(cfg, p.parent) is not None), None)
        if done is not None:
            echo(f"{name}: complete results for this configuration in {done}, not rerun")
            continue
        echo(f"{name}: running into {job}")
        run(cfg, job, echo=lambda line, n=name: print(line) if line.startswith(n) else None)


def chapter5_markdown(directory: Path, figures_dir: Path | None = None) -> str:
    """The chapter-5 section from the experiment results below ``directory``; copies their
    figures and CSVs into ``figures_dir`` as ``<name>.png``/``<name>.csv``."""
    report = _experiments()
    found = load_experiments(directory)
    figures: dict[str, str | None] = {}
    for name, (exp, job) in found.items():
        figures[name] = None
        if figures_dir is None:
            continue
        figures_dir.mkdir(parents=True, exist_ok=True)
        for key, ext in (("figure", "png"), ("csv", "csv")):
            if exp.get(key) and (job / exp[key]).is_file():
                shutil.copyfile(job / exp[key], figures_dir / f"{name}.{ext}")
                if key == "figure":
                    figures[name] = f"{figures_dir.name}/{name}.png"
    provenance = (
        f"Produced by `{COMMAND}`, which runs each experiment at its default size "
        "(`python -m torchladar experiment=<name>`; the sizes are in the YAML files) into `runs/reproduction/`, "
        f"or, after the sweep `{SWEEP_COMMAND}`, by `{COMMAND} --experiments runs/reproduction`. Figures and CSVs: "
        "`docs/figures/<name>.png` and `.csv`.")
    return report.chapter5_markdown({k: v[0] for k, v in found.items()}, figures, provenance)


def main(argv: Sequence[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(prog=COMMAND, description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output Markdown file")
    parser.add_argument("--experiments", type=Path, default=None, metavar="DIR",
                        help="render chapter 5 from the experiment results below DIR (a finished sweep) "
                             "instead of running the experiments")
    parser.add_argument("--run-dir", type=Path, default=DEFAULT_RUN_DIR,
                        help="where the experiments run when --experiments is not given (default runs/reproduction)")
    args = parser.parse_args(argv)
    out = args.out
    if args.experiments is None:
        run_experiments(args.run_dir)
    directory = args.experiments if args.experiments is not None else args.run_dir
    out.parent.mkdir(parents=True, exist_ok=True)
    sections = [chapter3_markdown(chapter3_rows()), chapter5_markdown(directory, out.parent / "figures")]
    out.write_text(render(sections))
    print(f"wrote {out}")
    return out


if __name__ == "__main__":
    main()
