"""``lpvgen simulate``: a run too long to finish is refused up front; a misspelled profile is named
even without an output."""

import time

from lpvgen.cli.main import main


def test_a_duration_beyond_the_sample_limit_is_refused_at_once(pendulum_design, tmp_path, capsys):
    """``--duration 1e7`` ran for more than a minute (1e10 samples at h_min = 1 ms)."""
    design_file = tmp_path / "design.json"
    design_file.write_text(pendulum_design.dumps())
    start = time.monotonic()
    code = main(["simulate", str(design_file), "-o", str(tmp_path / "run.csv"), "--duration", "1e7"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and time.monotonic() - start < 10.0
    assert err == ("lpvgen simulate: error: --duration 1e7: 1e+10 samples at h_min = 0.001 s, at most 1e+06 "
                   "(about 80 s); shorten the run")
    assert not (tmp_path / "run.csv").exists()
    # imported after main() registered the commands, in their order (the usage line lists them)
    from lpvgen.cli.commands_analysis import MAX_SIMULATE_SAMPLES

    assert MAX_SIMULATE_SAMPLES * pendulum_design.polytope.h_min == 1000.0  # 1000 s of the pendulum pass


def test_a_misspelled_profile_is_named_before_the_missing_output(pendulum_design, tmp_path, capsys):
    """Without -o it said "nothing to write" and hid the misspelling."""
    design_file = tmp_path / "design.json"
    design_file.write_text(pendulum_design.dumps())
    assert main(["simulate", str(design_file), "--profile", "sinus"]) == 2
    assert capsys.readouterr().err.strip() == ("lpvgen simulate: error: --profile 'sinus': use one of constant, "
                                               "sine, square, random, jitter")


def test_the_square_profile_s_switching_period_can_be_set(pendulum_design, tmp_path, capsys):
    """``--square-period``: the square profile's period was fixed at 24 s."""
    import csv

    design_file = tmp_path / "design.json"
    design_file.write_text(pendulum_design.dumps())
    out = tmp_path / "run.csv"
    assert main(["simulate", str(design_file), "--profile", "square", "--square-period", "0.5",
                 "--duration", "1.2", "--plant", "linear", "-o", str(out)]) == 0
    rows = list(csv.DictReader(out.open()))
    t = [float(r["t (s)"]) for r in rows]
    h = [float(r["h (s)"]) for r in rows]
    switches = [t[k + 1] for k in range(len(h) - 1) if h[k + 1] != h[k]]
    assert len(switches) == 4  # h_min for 0.25 s, h_max for 0.25 s, ... over 1.2 s
    assert all(abs(s - 0.25 * (i + 1)) <= 0.003 for i, s in enumerate(switches))  # within one sample
    assert main(["simulate", str(design_file), "--square-period", "0.5", "-o", str(out)]) == 2
    assert "--square-period: only used with --profile square, not 'sine'" in capsys.readouterr().err
