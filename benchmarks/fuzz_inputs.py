"""Longer fuzz runs of the CLI than CI's: mutated specs (real synthesis) and mutated design.json files.

The strategies and checks are those of tests/cli/test_fuzz_inputs.py (exit code in {0, 2, 3}, one error
line, no traceback, nothing written outside the output path, nothing at all on failure). Here the
synthesis is real (each spec's own ``time_limit``, capped by ``--time-limit``), design.json files go
through both ``emit`` and ``verify``, and every emit that succeeds is checked again with ``verify``:
C written for a design that does not verify is counted as a failure. Failures are collected, not
stopped at; the first few are printed.

Run::

    PYTHONPATH=. python benchmarks/fuzz_inputs.py [--specs 500] [--designs 300] [--time-limit 20] [--seed 0]
"""

import argparse
import collections
import json
import re
import sys
import tempfile
import time
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[1] / "tests" / folder) for folder in ("", "cli")]

import test_fuzz_inputs as fuzz  # noqa: E402
from conftest import cached_design, pendulum_spec_text  # noqa: E402
from hypothesis import HealthCheck, Phase, given, seed, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def _cap_time_limit(text: str, seconds: float) -> str:
    """The spec with ``synthesis.time_limit`` at most ``seconds`` (added if absent)."""
    if "[synthesis]" not in text:
        return text
    text = re.sub(r"(?m)^time_limit\s*=.*$", "", text)
    return text.replace("[synthesis]", f"[synthesis]\ntime_limit = {seconds}", 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--specs", type=int, default=500)
    parser.add_argument("--designs", type=int, default=300)
    parser.add_argument("--time-limit", type=float, default=20.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="lpvgen-fuzz-"))
    codes: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    failures: list[tuple[str, str, str]] = []
    common = dict(deadline=None, database=None, phases=[Phase.generate],
                  suppress_health_check=list(HealthCheck))

    def record(kind: str, sample: str, check) -> None:
        try:
            codes[kind][check()] += 1
        except AssertionError as error:
            failures.append((kind, str(error).splitlines()[0][:300], sample[:300]))
            codes[kind]["FAIL"] += 1

    @seed(args.seed)
    @settings(max_examples=args.specs, **common)
    @given(text=fuzz.mutated_spec_text())
    def specs(text):
        text = _cap_time_limit(text, args.time_limit)
        record("spec → design", text, lambda: fuzz.check_spec(text, folder))

    document = json.loads(cached_design(pendulum_spec_text()).dumps())

    @seed(args.seed)
    @settings(max_examples=args.designs, **common)
    @given(data=st.data())
    def designs(data):
        text = fuzz.to_json(data.draw(fuzz.mutated_document((document,))))
        record("design.json → emit", text, lambda: fuzz.check_design_json(text, folder, "emit"))
        if (folder / "out").exists():  # emit wrote C: the design must verify
            code, err = fuzz.run_cli(["verify", str(folder / "design.json")])
            if code != 0:
                failures.append(("emit of a design that does not verify", err.strip()[:300], text[:300]))
        record("design.json → verify", text, lambda: fuzz.check_design_json(text, folder, "verify"))

    start = time.perf_counter()
    specs()
    designs()
    print(f"{sum(sum(c.values()) for c in codes.values())} runs in {time.perf_counter() - start:.0f} s")
    for kind, counter in codes.items():
        print(f"  {kind}: " + ", ".join(f"exit {k}: {v}" for k, v in sorted(counter.items(), key=str)))
    print(f"{len(failures)} failures")
    for kind, message, sample in failures[:10]:
        print(f"- {kind}: {message}\n    input: {sample!r}")


if __name__ == "__main__":
    main()
