"""The generator of docs/reproduction.md (tools/reproduction.py, ``python -m tools.reproduction``).

tests/test_link_budget.py checks the numbers against hand arithmetic; this checks that the
document shows them: every quantity is there, each ``budget=thesis`` value is within its
row's stated tolerance of the thesis, the rendered Markdown holds each row, ``main --out
--experiments DIR`` writes the file with the chapter-5 sections of the experiments found in DIR
(and copies their figures), and the committed docs/reproduction.md has the chapter-3 part the
command writes now and a chapter-5 section for every experiment (re-running the experiments
is too slow for the default suite; tests/test_experiments.py checks them).
"""

from __future__ import annotations

import pytest

from tools import reproduction as rp
from torchladar.link_budget import LinkBudget

# The numbers the thesis prints in sections 3.3-3.6, by a word of the row name.
THESIS_QUANTITIES = {
    "G_t": "7.323e12", "A_ill": "0.4852", "P_r": "0.165e-12", "direct detection: signal": "1.33e-26",
    "P_n-th": "2.26e-13", "P_n-sh": "2.56e-16", "direct-detection SNR": "-132",
    "coherent: signal": "8.10e-17", "coherent: shot": "2.56e-13", "coherent SNR": "-38",
    "compression gain": "40", "after pulse compression": "2", "Delta_R": "0.576",
    "integration gain": "10", "final SNR": "12", "sigma_R": "0.103",
}


@pytest.fixture(scope="module")
def rows() -> list[rp.Row]:
    return rp.chapter3_rows()


def _row(rows, word: str) -> rp.Row:
    (match,) = [r for r in rows if word in r.name]
    return match


def test_every_quantity_is_a_row(rows):
    for word, printed in THESIS_QUANTITIES.items():
        assert _row(rows, word).thesis == printed
    stretch = _row(rows, "snr_stretch_db")
    assert stretch.thesis is None and stretch.tolerance is None and stretch.difference == "-"
    assert len(rows) == len(THESIS_QUANTITIES) + 1
    assert all(r.reason for r in rows)


def test_rows_are_the_link_budget(rows):
    t, p = LinkBudget.thesis_example("thesis"), LinkBudget.thesis_example("physical")
    for word, field in [("G_t", "transmitter_gain"), ("P_r", "received_power_w"),
                        ("coherent SNR", "snr_coherent_db"), ("sigma_R", "range_accuracy_m"),
                        ("snr_stretch_db", "snr_stretch_db")]:
        assert _row(rows, word).compat == getattr(t, field)
        assert _row(rows, word).physical == getattr(p, field)


def test_compat_values_are_within_their_tolerance(rows):
    for r in rows:
        if r.thesis is not None:
            assert abs(r.compat - r.thesis_value) <= r.tolerance, (r.name, r.compat, r.thesis)


def test_tolerance_and_difference_rules():
    half_unit = rp.Row("x", "", "7.323e12", 0.0, 0.0, "")
    assert half_unit.tolerance == pytest.approx(0.0005e12)
    assert rp.Row("x", "dB", "-38", 0.0, 0.0, "").tolerance == pytest.approx(0.5)
    assert rp.Row("x", "W", "0.165e-12", 0.0, 0.0, "", rel_tol=0.011).tolerance == pytest.approx(0.011 * 0.165e-12)
    assert rp.Row("x", "dB", "-38", 0.0, -33.0, "").difference == "+5.00 dB"
    assert rp.Row("x", "W", "2e-13", 0.0, 4e-13, "").difference == "+100 % (+3.01 dB)"
    assert rp.Row("x", "m", "0.1", 0.0, 0.05, "").difference == "-50 %"


def test_markdown_shows_every_row(rows):
    md = rp.chapter3_markdown(rows)
    assert md.startswith("## Chapter 3: link budget\n")
    for r in rows:
        line = next(x for x in md.splitlines() if x.startswith(f"| {r.name.replace('|', chr(92) + '|')} |"))
        cells = [c.strip() for c in line.strip("|").split(" | ")]
        assert cells[3] == rp._fmt(r.compat) and cells[4] == rp._fmt(r.physical)
        assert cells[5] == r.difference
    assert "python -m torchladar budget=thesis" in md
    for key in ("aperture_constant", "solid_angle", "coherent_factor", "incoherent_shot_current_a",
                "coherent_shot_current_a", "electron_charge_c", "near_field"):
        assert f"| `{key}` |" in md


def test_render_appends_later_sections(rows):
    doc = rp.render([rp.chapter3_markdown(rows), "## Chapter 5: simulation\n\ntables\n"])
    assert doc.startswith("# ")
    assert rp.COMMAND in doc.split("## Chapter 3")[0]  # the intro names the command
    assert doc.index("## Chapter 3: link budget") < doc.index("## Chapter 5: simulation")


CHAPTER5_HEADINGS = ("### Tables 5-1 to 5-4", "### Figure 5-5", "### Table 5-5", "### Minimum detectable power",
                     "### Table 5-6", "### Table 5-7", "### Table 5-8", "### Range accuracy")


def test_main_writes_the_file(tmp_path, capsys):
    from torchladar.app import compose, run

    sweep = tmp_path / "sweep"
    for name in ("noise_tables", "lo_snr"):  # the closed-form experiments: fast
        run(compose([f"experiment={name}"]), sweep / f"0_experiment={name}", echo=lambda *a: None)
    out = tmp_path / "docs" / "reproduction.md"
    assert rp.main(["--out", str(out), "--experiments", str(sweep)]) == out
    text = out.read_text()
    assert text.startswith(rp.render([rp.chapter3_markdown(rp.chapter3_rows())]))
    assert rp.CHAPTER5_HEADING in text
    assert "### Tables 5-1 to 5-4" in text and "### Figure 5-5" in text
    assert "278 of the 280 printed entries" in text
    assert "Not in the results: run `python -m torchladar experiment=integration`" in text
    for name in ("noise_tables", "lo_snr"):
        assert (out.parent / "figures" / f"{name}.png").is_file() and (out.parent / "figures" / f"{name}.csv").is_file()
        assert f"](figures/{name}.png)" in text
    assert str(out) in capsys.readouterr().out


def test_load_experiments_finds_complete_results_only(tmp_path):
    from torchladar.app import compose, run

    run(compose(["experiment=lo_snr"]), tmp_path / "a", echo=lambda *a: None)
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "results.json").write_text('{"complete": false, "experiment": {"name": "lo_snr"}}')
    found = rp.load_experiments(tmp_path)
    assert list(found) == ["lo_snr"] and found["lo_snr"][1] == tmp_path / "a"


def test_committed_document_is_current():
    doc = rp.DEFAULT_OUT.read_text()
    assert doc.startswith(rp.render([rp.chapter3_markdown(rp.chapter3_rows())])), (
        f"the chapter-3 part of docs/reproduction.md is stale: regenerate it with `{rp.COMMAND}`")
    chapter5 = doc.split(rp.CHAPTER5_HEADING, 1)
    assert len(chapter5) == 2, "docs/reproduction.md has no chapter-5 section"
    for heading in CHAPTER5_HEADINGS:
        assert heading in chapter5[1], heading
    assert "Not in the results" not in chapter5[1]
    for name in ("noise_tables", "lo_snr", "integration", "mdp_modulation", "mdp_nep", "mdp_lo", "range_accuracy"):
        assert f"](figures/{name}.png)" in chapter5[1]
        assert (rp.DEFAULT_OUT.parent / "figures" / f"{name}.png").is_file()


def test_run_experiments_runs_and_then_reuses(tmp_path, capsys):
    rp.run_experiments(tmp_path, ["lo_snr"])
    assert (tmp_path / "lo_snr" / "results.json").is_file()
    capsys.readouterr()
    rp.run_experiments(tmp_path, ["lo_snr"])
    assert "not rerun" in capsys.readouterr().out
