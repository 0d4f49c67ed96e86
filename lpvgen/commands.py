"""The subcommands of the CLI (registered into :mod:`lpvgen.cli`). Each is a thin wrapper."""

import argparse
import logging
import sys
from pathlib import Path

from .cli import command
from .errors import SpecError

log = logging.getLogger("lpvgen")


def _load_design_or_spec(path: str):
    """A Design from ``design.json``, or by designing from a ``.toml`` spec."""
    from .design import Design, design
    from .spec import load_spec

    file = Path(path)
    if file.suffix.lower() == ".toml":
        spec = load_spec(file)
        log.info("designing %s from %s", spec.name, file)
        return design(spec)
    return Design.load(file)


def _design_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("spec", help="design specification (TOML)")
    parser.add_argument("-o", "--output", default="design.json",
                        help="design file to write (default: design.json)")


@command("design", "design a certified LPV controller from a spec and write design.json", _design_args)
def run_design(args: argparse.Namespace) -> int:
    """``lpvgen design SPEC -o design.json``."""
    from .design import design
    from .spec import load_spec

    spec = load_spec(args.spec)
    result = design(spec)
    result.save(args.output)
    g = result.gamma
    print(f"{result.name}: {result.polytope.kind} polytope, N = {result.polytope.order}, "
          f"{result.polytope.num_vertices} vertices; γ_opt = {g['optimal']:.6g}, "
          f"γ_certified = {g['certified']:.6g} ({result.solver['name']}); wrote {args.output}")
    return 0


def _verify_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("design", help="design.json to check")


@command("verify", "re-run the independent certificate of a design.json", _verify_args)
def run_verify(args: argparse.Namespace) -> int:
    """``lpvgen verify DESIGN``: exit 0 if certified, 3 if not."""
    from .augment import build_augmented_plant
    from .design import Design
    from .errors import NotCertifiedError
    from .verify import certify

    loaded = Design.load(args.design)
    augmented = build_augmented_plant(loaded.spec)
    cert = certify(augmented, loaded.synthesis_controller.vertices, loaded.controller.vertices,
                   loaded.lyapunov, loaded.gamma["backoff"], loaded.spec.synthesis.certificate_periods)
    if not cert.passed:
        raise NotCertifiedError(f"{args.design}: {cert.failures[0]}")
    print(f"{args.design}: certified, γ = {cert.gamma_certified:.6g}; exact-plant H∞ max "
          f"{cert.hinf_exact_max:.6g} over {cert.num_periods} periods; closed-loop spectral radius "
          f"<= {max(cert.grid_spectral_radius, cert.implemented_spectral_radius):.9f}")
    return 0


def _emit_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", help="design.json, or a spec (.toml) to design first")
    parser.add_argument("--target", choices=["c"], default="c", help="output language (default: c)")
    parser.add_argument("-o", "--output", help="output folder (default: build/<prefix>)")
    parser.add_argument("--precision", choices=["double", "single"], default="double",
                        help="C floating-point type (default: double)")
    parser.add_argument("--prefix", help="C identifier prefix (default: the spec's name)")
    parser.add_argument("--force", action="store_true",
                        help="write into a folder that holds other files and no lpvgen-manifest.json "
                             "(they are left alone; lpvgen never replaces a file it did not write)")


@command("emit", "emit the controller as C99 sources (tables, α(h), runtime, CMake, example)", _emit_args)
def run_emit(args: argparse.Namespace) -> int:
    """``lpvgen emit --target c (SPEC|DESIGN) [-o DIR] [--precision ...] [--prefix ...] [--force]``."""
    from .emit import emit

    prefix = args.prefix
    if prefix is not None and not prefix:
        raise SpecError("--prefix: must not be empty")
    loaded = _load_design_or_spec(args.source)
    outdir = Path(args.output) if args.output else Path("build") / (prefix or loaded.name)
    emit(loaded, outdir, target=args.target, precision=args.precision, prefix=prefix, force=args.force)
    print(f"{loaded.name}: wrote {args.target.upper()} ({args.precision}) to {outdir}")
    return 0


def main_help() -> None:  # pragma: no cover - convenience for `python -m lpvgen.commands`
    """Print the CLI help."""
    from .cli import build_parser

    build_parser().print_help(sys.stdout)
