"""``lpvgen simulate``: a run too long to finish is refused up front; a misspelled profile is named
even without an output."""

import time

from lpvgen.cli import main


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
    from lpvgen.commands_analysis import MAX_SIMULATE_SAMPLES

    assert MAX_SIMULATE_SAMPLES * pendulum_design.polytope.h_min == 1000.0  # 1000 s of the pendulum pass


def test_a_misspelled_profile_is_named_before_the_missing_output(pendulum_design, tmp_path, capsys):
    """Without -o it said "nothing to write" and hid the misspelling."""
    design_file = tmp_path / "design.json"
    design_file.write_text(pendulum_design.dumps())
    assert main(["simulate", str(design_file), "--profile", "sinus"]) == 2
    assert capsys.readouterr().err.strip() == ("lpvgen simulate: error: --profile 'sinus': use one of constant, "
                                               "sine, square, random, jitter")
