"""The subcommands of the CLI (registered in :mod:`lpvgen.cli.registry`). Each is a thin wrapper."""

import argparse
import logging
from pathlib import Path

from lpvgen.cli.registry import command
from lpvgen.runtime.errors import NotCertifiedError, SpecError
from lpvgen.runtime.outputs import check_output_folder, output_file_target, require_output_folder

log = logging.getLogger("lpvgen")


def _load_design_or_spec(path: str, before_design=None):
    """A Design from ``design.json``, or by designing from a ``.toml`` spec.

    ``before_design(name)``, if given, runs once the design's name is known and before any synthesis
    (a check of the output folder, so that a refused folder costs no design).
    """
    from lpvgen.artifact.design_record import Design

    file = Path(path)
    if file.suffix.lower() == ".toml":
        from lpvgen.pipeline.design import design  # the synthesis, imported only to run it
        from lpvgen.spec.document import load_spec

        spec = load_spec(file)
        if before_design is not None:
            before_design(spec.name)
        log.info("designing %s from %s", spec.name, file)
        result = design(spec)
        for line in gamma_lines(result):
            print(line)
        return result
    loaded = Design.load(file)
    if before_design is not None:
        before_design(loaded.name)
    return loaded


def design_output_path(value: str) -> Path:
    """The design file of ``-o``: an existing folder or a path ending in ``/`` gets ``design.json`` inside."""
    path = Path(value)
    if value.endswith(("/", "\\")) or path.is_dir():
        if not path.is_dir():
            raise SpecError(f"-o {value}: the folder does not exist; create it, or give a file name such "
                            "as design.json")
        inside = path / "design.json"
        output_file_target(inside, "-o")  # a FIFO or device of that name: refused before the design
        return inside
    return require_output_folder(value, "-o")


def vertex_words(polytope) -> str:
    """What the vertex LMI's γ covers: "Taylor vertices", or "grid periods" (the exact plant there)."""
    return "grid periods" if polytope.kind == "grid" else "Taylor vertices"


def gamma_lines(result) -> list[str]:
    """What a design guarantees, in words: γ_opt, γ_certified and the numbers to judge it by.

    Those are the frozen-period norm of this loop, the exact-grid γ and the best LTI controller at the
    worst period. A second line says when ``γ_certified > 1`` that the weighted specs are not met,
    naming the output with the largest frozen gain and the period where it peaks. (When γ_certified is
    far above the best LTI controller, the design has already warned, once, what that costs and what to
    try.)
    """
    from lpvgen.synthesis.exact_grid import GRID_PERIODS

    g = result.gamma
    lines = [f"{result.name}: γ_opt = {g.optimal:.6g}, γ_certified = {g.certified:.6g} (exact sampled "
             f"plant, arbitrary switching of h, {_schedule_words(result)}; {vertex_words(result.polytope)} "
             f"{g.taylor_vertices:.6g}); {frozen_loop_words(g.frozen_loop_norm, g.frozen_loop_gap)}"]
    if g.exact_grid is not None:
        cost = "grid" if result.polytope.kind == "grid" else "polytope"
        lines[0] += (f"; the same LMIs on the exact plant at {GRID_PERIODS} periods reach {g.exact_grid:.6g} "
                     f"({cost} cost ×{g.certified / g.exact_grid:.3g})")
    if g.certified_reduced is not None or g.certified_grid is not None:
        kept = (("reduced", g.certified_reduced), ("grid", g.certified_grid))
        lines[0] += "; polytope = auto kept the lowest of " + ", ".join(
            f"{kind} {value:.6g}" for kind, value in kept if value is not None)
    switching = result.spec.sampling.switching
    if not switching.arbitrary:
        lines[0] += (f"; the spec claims {switching.describe()} (sampling.max_rate, dwell), which "
                     "γ_certified covers")
    if g.parameter_dependent is not None:
        lines[0] += (f"; the same controller with a parameter-dependent Lyapunov matrix (one per grid "
                     f"period, {pd_class_words(switching)}): γ = {g.parameter_dependent:.6g}")
    lines[0] += "; " + lti_optimum_words(g.certified, g.lti_optimum, g.lti_optimum_period)
    worst = result.certificate.worst_channel
    if g.certified > 1.0 and worst:
        lines.append(f"{result.name}: γ_certified = {g.certified:.6g} > 1: the weighted specs are not "
                     f"met; the largest frozen gain is {_z_name(result, worst.index)} = "
                     f"{worst.gain:.4g} at h = {1e3 * worst.period:.6g} ms")
    if getattr(result, "saturation", None) is not None:
        lines.append(f"{result.name}: {result.saturation.summary()}")
    return lines


def pd_class_words(switching) -> str:
    """The switching the parameter-dependent proof covers, in words.

    The claimed class: a dwell time alone by the arbitrary-rate proof, which covers it; a rate bound by
    the proof on the pairs of periods within it.
    """
    if switching.max_rate is None:
        return ("arbitrary switching" if switching.arbitrary
                else f"arbitrary switching, which covers the claimed {switching.describe()}")
    return switching.describe()


def frozen_loop_words(norm: float, gap: float) -> str:
    """"frozen-period norm of this loop 1.13426 (gap 2.92 %)"."""
    return f"frozen-period norm of this loop {norm:.6g} (gap {100 * gap:.3g} %)"


def lti_optimum_words(certified: float, optimum: float | None, period: float | None,
                      failure: str = "not computed, see the warning") -> str:
    """"best LTI controller at the worst period 1.05988 (h = 1 ms; γ_certified is 1.1× it)"."""
    if optimum is None:
        return f"best LTI controller at the worst period: {failure}"
    where = f"h = {1e3 * period:.6g} ms; " if period is not None else ""
    return (f"best LTI controller at the worst period {optimum:.6g} ({where}γ_certified is "
            f"{certified / optimum:.3g}× it)")


def _schedule_words(result) -> str:
    """Which period the certified loop gives the C (``sampling.schedule``), in words."""
    if result.spec.sampling.schedule == "behind":
        return "the interval behind, each update a sample late (step_behind)"
    return "controller at the interval ahead"


def _z_name(result, index: int) -> str:
    """The name of performance output ``index``: from spec.signals.z, else the augmented plant's."""
    signals = result.spec.signals
    if signals is not None and len(signals.z) > index:
        return signals.z[index].label()
    if signals is not None and result.spec.kind == "tracking":  # z = [W_e·e (tracked rows); W_u·u]
        tracked = len(signals.tracked)
        if index < tracked:
            return f"W_e·(tracking error of {signals.tracked[index].label()})"
        if index - tracked < len(signals.inputs):
            return f"W_u·{signals.inputs[index - tracked].label()}"
    from lpvgen.synthesis.augment import build_augmented_plant

    return build_augmented_plant(result.spec).z_names[index]


def _design_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("spec", help="design specification (TOML)")
    parser.add_argument("-o", "--output", default="design.json",
                        help="design file to write, or a folder to write design.json into (default: "
                             "design.json in the current folder)")


@command("design", "design a certified LPV controller from a spec and write design.json", _design_args)
def run_design(args: argparse.Namespace) -> int:
    """``lpvgen design SPEC -o design.json``."""
    from lpvgen.pipeline.design import design
    from lpvgen.spec.document import load_spec

    output = design_output_path(args.output)
    spec = load_spec(args.spec)
    result = design(spec)
    result.save(output)
    polytope = result.polytope
    structure = (f"grid of {polytope.num_vertices} exact-plant periods" if polytope.kind == "grid" else
                 f"{polytope.kind} polytope, N = {polytope.order}, {polytope.num_vertices} vertices")
    if spec.sampling.auto_polytope:
        structure += " (polytope = auto)"
    print(f"{result.name}: {structure} ({result.solver.name}); wrote {output}")
    for line in gamma_lines(result):
        print(line)
    return 0


def _verify_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("design", help="design.json to check")
    parser.add_argument("--precision", choices=["double", "single", "q31", "q15"], default="double",
                        help="with anti-windup: also re-prove the saturation region for the rounded tables "
                             "and E of the C that `emit --precision` writes (docs/antiwindup.md) (default: "
                             "double, whose C holds the design's own)")


@command("verify", "re-run the independent certificate of a design.json", _verify_args)
def run_verify(args: argparse.Namespace) -> int:
    """``lpvgen verify DESIGN``: exit 0 if certified, 3 if not."""
    from lpvgen.artifact.design_record import Design
    from lpvgen.certificate.emitted_proof import GAMMA_AGREEMENT, prove_emitted
    from lpvgen.certificate.lti_optimum import lti_optimum
    from lpvgen.certificate.verify import certify
    from lpvgen.synthesis.augment import build_augmented_plant
    from lpvgen.synthesis.lmi import sdp_solver_for

    loaded = Design.load(args.design)
    augmented = build_augmented_plant(loaded.spec)
    cert = certify(augmented, loaded.synthesis_controller.vertices, loaded.controller.vertices,
                   loaded.lyapunov, loaded.gamma.backoff, loaded.spec.synthesis.certificate_periods,
                   solver=sdp_solver_for(loaded.solver.name))
    if not cert.passed:
        raise NotCertifiedError(f"{args.design}: {cert.failures[0]}")
    # Only the guarantee is a claim to refuse on, as emit does: the Taylor-vertex γ and the frozen-period
    # maximum are printed below as recomputed here, whatever the file says of them (a file that emit
    # accepts is not refused by verify, and the other way round)
    field, claimed = "gamma.certified", loaded.gamma.certified
    if not abs(cert.gamma_certified - claimed) <= GAMMA_AGREEMENT * abs(claimed):
        raise NotCertifiedError(f"{args.design}: {field}: the file claims {claimed:.9g}, the certificate "
                                f"computes {cert.gamma_certified:.9g}; re-run `lpvgen design`")
    emitted = prove_emitted(loaded, args.design)  # the vertices emit renders, proved themselves
    parameter_dependent = _verify_parameter_dependent(loaded, augmented, args.design)
    if loaded.spec.sampling.schedule == "behind":
        print(f"{args.design}: the interval behind: {loaded.name}_step_behind runs the update of each sample "
              "a sample late, over the measured interval; that is the loop proved below")
    proof = cert.exact
    radius = max(cert.grid_spectral_radius, cert.implemented_spectral_radius)
    bound = (loaded.solver.options or {}).get("lyapunov_bound_used", loaded.spec.synthesis.lyapunov_bound)
    optimum = lti_optimum(augmented, loaded.solver.name, bound)  # recomputed, like every number printed here
    best_lti = lti_optimum_words(cert.gamma_certified, optimum.upper, optimum.period, optimum.failure)
    print(f"{args.design}: certified, γ = {emitted.gamma:.6g} for the emitted controller on the exact "
          f"sampled plant under arbitrary switching ({emitted.lyapunov} Lyapunov matrix, "
          f"{emitted.seconds:.2g} s; synthesis controllers {cert.gamma_certified:.6g}, "
          f"{proof['lyapunov']} matrix); {vertex_words(loaded.polytope)} {cert.gamma_taylor_vertices:.6g}; "
          f"{frozen_loop_words(cert.frozen_loop_norm, cert.frozen_loop_gap)} over {cert.num_periods} "
          f"periods; {best_lti}; "
          f"closed-loop spectral radius <= {radius:.9f}")
    if parameter_dependent is not None:
        print(f"{args.design}: the synthesis controllers with the stored parameter-dependent Lyapunov "
              f"matrices (one per grid period, {pd_class_words(loaded.spec.sampling.switching)}): "
              f"γ = {parameter_dependent:.6g}, "
              "re-proved")
    if loaded.anti_windup is not None:
        _verify_saturation(loaded, args.design, getattr(args, "precision", "double"))
    return 0


def _verify_parameter_dependent(loaded, augmented, origin: str) -> float | None:
    """Re-prove ``gamma.parameter_dependent`` from ``lyapunov.parameter_dependent`` (numpy, no solver)."""
    from lpvgen.certificate.brl import CongruentBrl
    from lpvgen.certificate.emitted_proof import GAMMA_AGREEMENT
    from lpvgen.certificate.pd_lyapunov import prove_parameter_dependent

    matrices, claimed = loaded.lyapunov.parameter_dependent, loaded.gamma.parameter_dependent
    if matrices is None and claimed is None:
        return None
    if matrices is None or claimed is None:
        raise NotCertifiedError(f"{origin}: gamma.parameter_dependent and lyapunov.parameter_dependent come "
                                "together; re-run `lpvgen design`")
    raw = loaded.synthesis_controller.vertices
    brl = CongruentBrl.from_lyapunov(loaded.lyapunov, raw[0].A.shape[0])
    proof = prove_parameter_dependent(augmented, raw, brl, matrices, loaded.gamma.certified,
                                      loaded.spec.sampling.max_rate)
    if not abs(proof.gamma - claimed) <= GAMMA_AGREEMENT * abs(claimed):
        raise NotCertifiedError(f"{origin}: gamma.parameter_dependent: the file claims {claimed:.9g}, the "
                                f"proof with its matrices computes {proof.gamma:.9g}; re-run `lpvgen design`")
    return proof.gamma


def _verify_saturation(loaded, origin: str, precision: str = "double") -> None:
    """Re-check the anti-windup region in numpy; NotCertifiedError if it fails or the file claims more.

    ``precision`` other than double: the region is also re-proved for the rounded tables and E of the
    C in that precision (as ``emit`` does before writing it).
    """
    from lpvgen.certificate.saturation_certificate import check_saturation
    from lpvgen.synthesis.antiwindup import saturated_plant

    check = check_saturation(saturated_plant(loaded.spec), loaded.controller, loaded.anti_windup)
    if not check.holds:
        raise NotCertifiedError(f"{origin}: anti_windup: the region fails its numpy check "
                                f"({check.margins()})")
    claimed = loaded.saturation
    if claimed is not None and (claimed.radius > check.radius * (1 + 1e-9)
                                or claimed.reference_step > check.reference_step * (1 + 1e-9)):
        raise NotCertifiedError(f"{origin}: anti_windup.check: the file claims a region of "
                                f"{claimed.radius:.9g} and a step of {claimed.reference_step:.9g}, the check "
                                f"computes {check.radius:.9g} and {check.reference_step:.9g}; "
                                "re-run `lpvgen design`")
    print(f"{origin}: {check.summary()}")
    if precision == "single":
        from lpvgen.codegen.emit import float32_region

        try:
            region = float32_region(loaded)
        except NotCertifiedError as error:
            raise NotCertifiedError(f"{origin}: --precision single: {error}") from None
        print(f"{origin}: single: {region.summary('the float32 tables')}")
    elif precision in ("q31", "q15"):
        from lpvgen.codegen.fixedpoint.emit import quantised_region
        from lpvgen.codegen.fixedpoint.plan import plan_fixed_point

        spec = loaded.spec
        plan = plan_fixed_point(loaded.controller, spec.signals, spec.sampling.tick_hz, precision)
        try:
            region = quantised_region(loaded, plan)
        except NotCertifiedError as error:
            raise NotCertifiedError(f"{origin}: --precision {precision}: {error}") from None
        print(f"{origin}: {precision}: {region.summary(f'the {precision} tables')}")


def _emit_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", help="design.json, or a spec (.toml) to design first")
    parser.add_argument("--target", choices=["c"], default="c", help="output language (default: c)")
    parser.add_argument("-o", "--output", help="output folder (default: <prefix>/ in the current folder)")
    parser.add_argument("--precision", choices=["double", "single", "q31", "q15"], default="double",
                        help="C floating-point type, or fixed point q31 / q15 for MCUs without an FPU (needs "
                             "output ranges and sampling.tick_hz; docs/fixedpoint.md) (default: double)")
    parser.add_argument("--prefix", help="C identifier prefix (default: the spec's name)")
    parser.add_argument("--force", action="store_true",
                        help="write into a folder that holds other files and no lpvgen-manifest.json "
                             "(they are left alone; lpvgen never replaces a file it did not write)")
    parser.add_argument("--check", action="store_true",
                        help="after writing, with every compiler found ($CC, gcc, clang): compile the "
                             "folder with the strict warning flags (-Werror) and replay a closed loop of the "
                             "C against the Python reference (needs cffi); exit 3 if it fails, the folder "
                             "stays written")


@command("emit", "emit the controller as C99 sources (tables, α(h), runtime, CMake, example)", _emit_args)
def run_emit(args: argparse.Namespace) -> int:
    """``lpvgen emit --target c (SPEC|DESIGN) [-o DIR] [--precision ...] [--prefix ...] [--force]``."""
    prefix = args.prefix
    if prefix is not None and not prefix:
        raise SpecError("--prefix: must not be empty")
    def output_folder(name: str) -> Path:
        return Path(args.output) if args.output else Path(prefix or name)  # docs: README, "Output places"

    def check_folder_first(name: str) -> None:  # a refused folder costs no design and no proof
        check_output_folder(output_folder(name), (), force=args.force)

    loaded = _load_design_or_spec(args.source, check_folder_first)
    outdir = output_folder(loaded.name)
    if args.check and args.precision in ("q31", "q15"):
        raise SpecError(f"--check: not available with --precision {args.precision} (the fixed-point C is "
                        "checked bit for bit by lpvgen's tests, docs/fixedpoint.md); drop --check")
    if args.check:
        from lpvgen.codegen.check import require_tools

        compilers = require_tools()  # before writing: a missing tool is bad input (exit 2), nothing written
    if args.precision in ("q31", "q15"):
        from lpvgen.codegen.emit import emit_fixed_point

        for line in emit_fixed_point(loaded, outdir, precision=args.precision, prefix=prefix,
                                     force=args.force).summary():
            print(f"{loaded.name}: {line}")
        print(f"{loaded.name}: wrote {args.target.upper()} ({args.precision}) to {outdir}")
    else:
        from lpvgen.codegen.emit import emit_floating_point

        _, proof = emit_floating_point(loaded, outdir, target=args.target, precision=args.precision,
                                       prefix=prefix, force=args.force)
        behind = "" if loaded.spec.sampling.schedule == "ahead" else (
            f", for {prefix or loaded.name}_step_behind given the interval behind")
        print(f"{loaded.name}: wrote {args.target.upper()} ({args.precision}) to {outdir}; γ_certified = "
              f"{proof.gamma:.6g}, proved for the emitted vertex matrices on the exact sampled plant{behind}")
    if args.check:
        from lpvgen.codegen.check import check_folder

        try:
            results = check_folder(loaded, outdir, compilers=compilers)
        except NotCertifiedError as error:
            raise NotCertifiedError(f"{outdir}: written but failed the check: {error}") from None
        for result in results:
            print(result.summary())
    return 0

