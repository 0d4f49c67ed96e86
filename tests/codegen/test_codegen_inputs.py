"""What enters the generated C: names (one identifier rule), hostile text, null pointers.

The spec's ``name`` and ``--prefix`` pass one rule
(lpvgen/spec/identifiers.py), tested here on the union of the cases the two old checks knew and the
ones that broke the build (CMake reserved targets, libc headers, overlong names); every string
from a design file that reaches a comment is made harmless (compiled with -Werror, trigraphs on);
the API documents its non-null precondition and asserts it only in debug builds.
"""

import copy
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import cached_design, pendulum_spec_text
from hypothesis import given, settings
from hypothesis import strategies as st
from test_codegen_c import CASES, WARNING_FLAGS, synthetic_controller

from lpvgen.cli.main import main
from lpvgen.codegen import c as codegen_c
from lpvgen.codegen import emit_c
from lpvgen.pipeline.design import integrity_hash
from lpvgen.runtime.errors import SpecError
from lpvgen.spec.document import parse_spec
from lpvgen.spec.identifiers import MAX_PREFIX_LENGTH, identifier_problem, prefix_problem

#: Names no prefix may take, with the reason the message gives.
BAD_PREFIXES = {
    "": "must be a C identifier", "1abc": "must be a C identifier", "a-b": "must be a C identifier",
    "a b": "must be a C identifier", "héllo": "must be a C identifier", "_private": "must be a C identifier",
    "_X": "must be a C identifier", "a__b": "'__'", "int": "keyword", "while": "keyword", "class": "keyword",
    "_Bool": "must be a C identifier", "lpv": "C runtime", "LPV": "C runtime", "lpv_runtime": "C runtime",
    "lpv_blend": "C runtime", "LPV_FLAG": "C runtime", "main": "C runtime", "all": "CMake reserves",
    "clean": "CMake reserves", "help": "CMake reserves", "install": "CMake reserves", "test": "CMake reserves",
    "ALL_BUILD": "CMake reserves", "Install": "CMake reserves", "stdio": "shadow the system header",
    "string": "shadow the system header", "Math": "shadow the system header", "unistd": "shadow the system header",
    "x" * (MAX_PREFIX_LENGTH + 1): "characters long", "p" * 250: "characters long",
}
GOOD_PREFIXES = ["t_pendulum", "Motor2", "a", "x" * MAX_PREFIX_LENGTH, "stdio_ctrl", "all_axes", "mainloop"]


@pytest.mark.parametrize("name", list(BAD_PREFIXES), ids=[n[:20] or "empty" for n in BAD_PREFIXES])
def test_spec_name_and_emit_prefix_refuse_the_same_names(name, tmp_path):
    reason = BAD_PREFIXES[name]
    assert reason in prefix_problem(name)
    text = pendulum_spec_text().replace('name = "t_pendulum"', f"name = {json.dumps(name)}")
    with pytest.raises(SpecError, match=re.escape(f"name = {name!r}: ")) as from_spec:
        parse_spec(text)
    assert reason in str(from_spec.value)
    with pytest.raises(SpecError, match=re.escape(f"prefix = {name!r}: ")) as from_emit:
        emit_c(synthetic_controller(CASES[0]), tmp_path / "out", prefix=name)
    assert reason in str(from_emit.value)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name", GOOD_PREFIXES)
def test_good_names_pass_both(name, tmp_path):
    assert prefix_problem(name) is None and identifier_problem(name) is None
    text = pendulum_spec_text().replace('name = "t_pendulum"', f'name = "{name}"')
    assert parse_spec(text).name == name
    assert (emit_c(synthetic_controller(CASES[0]), tmp_path / "out", prefix=name) / f"{name}.h").is_file()


def test_identifier_rule_alone_allows_runtime_and_cmake_words():
    """Signal names become macros inside the prefix's namespace: only C identifier rules apply."""
    for name in ("main", "all", "stdio", "lpv"):
        assert identifier_problem(name) is None
    for name in ("int", "a__b", "_x", "9a", "a-b"):
        assert identifier_problem(name) is not None


@pytest.mark.skipif(shutil.which("cmake") is None, reason="needs cmake")
def test_the_longest_prefix_builds_with_cmake(tmp_path):
    prefix = "p" * MAX_PREFIX_LENGTH
    folder = emit_c(synthetic_controller(CASES[1]), tmp_path / "out", prefix=prefix)
    build = folder / "cmake"
    for command in (["cmake", "-S", str(folder), "-B", str(build)], ["cmake", "--build", str(build)]):
        result = subprocess.run(command, capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stdout + result.stderr
    assert subprocess.run([str(build / f"{prefix}_example")], capture_output=True, timeout=60).returncode == 0


# -------------------------------------------------------------------------------- hostile text
HOSTILE = ["evil */ int x; /*", "/* nested", "end *", "trigraph ??/", "???/ and ??= and ??'",
           "line\nbreak\r\n#define BAD 1", "tab\there", "back\\", "bidi \u202e gnp.exe", "nul\0byte",
           "é unicode ✓", "**/*/", "/*/", "a?" + "?" * 5 + "/"]


@pytest.fixture(scope="module")
def hostile_design_file(tmp_path_factory) -> Path:
    """The pendulum design with hostile text wherever design.json text reaches the C, rehashed."""
    data = json.loads(cached_design(pendulum_spec_text()).dumps())
    data = copy.deepcopy(data)
    data["lpvgen_version"] = " | ".join(HOSTILE[:7])
    data["solver"]["name"] = " | ".join(HOSTILE[7:])
    data["controller"]["inputs"] = HOSTILE[:3]
    data["controller"]["outputs"] = [HOSTILE[4]]
    data["integrity"] = integrity_hash(data)
    path = tmp_path_factory.mktemp("hostile") / "design.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize("compiler", ["gcc", "clang"])
def test_hostile_text_from_design_json_compiles_warning_free(hostile_design_file, tmp_path, compiler):
    if shutil.which(compiler) is None:
        pytest.skip(f"{compiler} not installed")
    out = tmp_path / "out"
    assert main(["emit", str(hostile_design_file), "-o", str(out)]) == 0
    flags = [*WARNING_FLAGS, "-Wcomment", *(["-trigraphs", "-Wtrigraphs"] if compiler == "gcc" else ["-trigraphs"])]
    for source in ("t_pendulum.c", "lpv_runtime.c", "main.c"):
        result = subprocess.run([compiler, *flags, "-c", str(out / source), "-o", str(tmp_path / f"{source}.o")],
                                capture_output=True, text=True)
        assert result.returncode == 0 and result.stderr == "", result.stderr
    header = (out / "t_pendulum.h").read_text()
    assert "line break #define BAD 1" in header  # one line, inside the comment
    for name in ("t_pendulum.h", "t_pendulum.c", "README.md", "CMakeLists.txt"):
        assert not re.search(r"^\s*#define BAD", (out / name).read_text(), re.MULTILINE), name


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet=st.sampled_from(list("/*?\\=()'!<>-\n\r\t x\u202e\0")), max_size=30))
def test_comment_text_never_opens_ends_or_splices_a_comment(text):
    line = codegen_c._comment(text)
    assert "/*" not in line and "*/" not in line and "??" not in line
    assert "\n" not in line and "\r" not in line and not line.endswith("\\")
    assert all(ch.isprintable() for ch in line)


# ------------------------------------------------------------------------------- null pointers
NULL_PROGRAM = """
#include "t_lpv.h"
int main(int argc, char **argv)
{
    t_lpv_state_t s;
    t_lpv_real y[T_LPV_NY] = {0};
    t_lpv_real u[T_LPV_NU];
    (void)argv;
    t_lpv_init(&s);
    t_lpv_step(argc > 1 ? &s : (t_lpv_state_t *)0, y, u);
    return 0;
}
"""


@pytest.fixture(scope="module")
def emitted(tmp_path_factory) -> Path:
    return emit_c(synthetic_controller(CASES[1]), tmp_path_factory.mktemp("null") / "out", prefix="t_lpv")


def test_header_states_the_non_null_precondition(emitted):
    header = (emitted / "t_lpv.h").read_text()
    assert "a null pointer is undefined" in header and "NDEBUG" in header


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_a_null_state_aborts_a_debug_build_with_an_assertion(emitted, tmp_path):
    (tmp_path / "null.c").write_text(NULL_PROGRAM)
    program = tmp_path / "null"
    subprocess.run(["gcc", *WARNING_FLAGS, f"-I{emitted}", str(tmp_path / "null.c"), str(emitted / "t_lpv.c"),
                    str(emitted / "lpv_runtime.c"), "-o", str(program)], check=True)
    assert subprocess.run([str(program), "valid"], capture_output=True).returncode == 0
    crashed = subprocess.run([str(program)], capture_output=True, text=True)
    assert crashed.returncode < 0 and "Assertion `s != 0 && y != 0 && u != 0' failed" in crashed.stderr


@pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("objdump") is None, reason="needs gcc, objdump")
def test_the_asserts_cost_nothing_with_ndebug(emitted, tmp_path):
    """-DNDEBUG gives the same machine code as the source with every assert line deleted."""
    source = (emitted / "t_lpv.c").read_text()
    stripped = tmp_path / "t_lpv.c"
    stripped.write_text("".join(line for line in source.splitlines(keepends=True)
                                if not line.strip().startswith("LPV_ASSERT(")))
    assert stripped.read_text() != source

    def code(path: Path) -> str:
        obj = tmp_path / f"{path.parent.name}.o"
        subprocess.run(["gcc", *WARNING_FLAGS, "-DNDEBUG", f"-I{emitted}", "-c", str(path), "-o", str(obj)],
                       check=True)
        disassembly = subprocess.run(["objdump", "-d", "--no-show-raw-insn", str(obj)], capture_output=True,
                                     text=True, check=True).stdout
        return disassembly.split("Disassembly", 1)[1]

    release = code(emitted / "t_lpv.c")
    assert "__assert_fail" not in release
    assert release == code(stripped)


# ------------------------------------------------------------------------------- true comments
def test_comments_describe_the_tables_as_the_generator_writes_them(emitted):
    """The state rows hold A_i - I (their values: test_vertex_table_literals_are_exact)."""
    source = (emitted / "t_lpv.c").read_text()
    layout = source[:source.index("t_lpv_vertex_tables[")]
    assert "[ A_i - I  B_i ]" in layout and "[ A_i  B_i ]" not in layout
    header = (emitted / "t_lpv.h").read_text()
    assert "theta = [C D; A-I B]" in header and "x = x + ((A - I) x + B y)" in header
    cbuild = (Path(__file__).resolve().parents[1] / "cbuild.py").read_text()
    assert "[C D; A B]" not in cbuild
