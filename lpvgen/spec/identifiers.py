"""The one rule for names that reach the generated C: identifiers and the design prefix.

:func:`identifier_problem` says why a string cannot be a C identifier of the generated code (a
signal name, say): it must be ``[A-Za-z][A-Za-z0-9_]*``, at most :data:`MAX_IDENTIFIER_LENGTH`
characters, not a C (C99/C11) or C++ keyword, and not reserved (no leading ``_``, no ``__``).

:func:`prefix_problem` adds what the prefix (``name`` in the spec, ``--prefix``) also names: the
files ``{prefix}.h``/``{prefix}.c`` (so not a C or POSIX header such as ``stdio``, which the
include path would shadow, and not ``main`` or ``lpv_runtime``), the CMake targets ``{prefix}``
and ``{prefix}_example`` (so not a reserved target such as ``all`` or ``install``), and every
generated symbol ``{prefix}_*``/``{PREFIX}_*`` (so not ``lpv`` or ``lpv_*``, the runtime's
namespace, and at most :data:`MAX_PREFIX_LENGTH` characters). Files and targets are compared
case-insensitively, as on case-insensitive file systems and Visual Studio generators.
"""

import re

#: Longest prefix: the longest generated name adds 16 characters (``_HAS_FEEDTHROUGH``), which
#: keeps every identifier within the 63 significant characters C99 guarantees (5.2.4.1), and
#: build paths (``CMakeFiles/{prefix}_example.dir/...``) far below file-system limits.
MAX_PREFIX_LENGTH = 32
#: Longest signal name: the same bound as the prefix. The longest macro of a signal,
#: ``{PREFIX}_U_MAX_{NAME}``, can then still pass C99's 63 significant characters, which the
#: emitter checks for the prefix it is given (:func:`lpvgen.codegen.c.macro_namer`).
MAX_IDENTIFIER_LENGTH = 32

_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")

#: C99 and C11 keywords, and the C++ keywords (the generated header is also valid C++).
C_KEYWORDS = frozenset("""
auto break case char const continue default do double else enum extern float for goto if inline int
long register restrict return short signed sizeof static struct switch typedef union unsigned void
volatile while _Bool _Complex _Imaginary _Alignas _Alignof _Atomic _Generic _Noreturn _Static_assert
_Thread_local
alignas alignof and and_eq asm bitand bitor bool catch char16_t char32_t char8_t class compl concept
consteval constexpr constinit const_cast co_await co_return co_yield decltype delete dynamic_cast
explicit export false friend mutable namespace new noexcept not not_eq nullptr operator or or_eq
private protected public reinterpret_cast requires static_assert static_cast template this
thread_local throw true try typeid typename using virtual wchar_t xor xor_eq
""".split())

#: Headers of the C library (C11) and of POSIX that a ``{prefix}.h`` beside the sources would
#: shadow in ``#include <...>`` through the include path.
SYSTEM_HEADERS = frozenset("""
assert complex ctype errno fenv float inttypes iso646 limits locale math setjmp signal stdalign
stdarg stdatomic stdbool stddef stdint stdio stdlib stdnoreturn string tgmath threads time uchar
wchar wctype
aio arpa cpio dirent dlfcn fcntl fmtmsg fnmatch ftw glob grp iconv langinfo libgen monetary mqueue
ndbm netdb nl_types poll pthread pwd regex sched search semaphore spawn strings stropts syslog tar
termios trace ulimit unistd utime utmpx wordexp alloca malloc memory features endian
""".split())

#: Target names CMake reserves (Makefile, Ninja and Visual Studio generators, CTest, CPack).
CMAKE_RESERVED_TARGETS = frozenset(name.lower() for name in """
all clean help install test package package_source edit_cache rebuild_cache depend preinstall
list_install_components ALL_BUILD ZERO_CHECK RUN_TESTS INSTALL PACKAGE Continuous Experimental Nightly
NightlyMemoryCheck
""".split())

#: Names taken by the files and symbols lpvgen emits beside the prefix's own.
RUNTIME_NAMES = frozenset({"lpv", "lpv_runtime", "main"})


def identifier_problem(name: object) -> str | None:
    """Why ``name`` cannot be an identifier of the generated C, or None if it can.

    Parameters
    ----------
    name : object
        The candidate.

    Returns
    -------
    str or None
        A phrase such as ``"must be a C identifier: ..."`` (for ``"<field> = <name>: <phrase>"``).

    """
    if not isinstance(name, str) or not _IDENTIFIER.match(name):
        return ("must be a C identifier (letters, digits, _; not starting with a digit or _, no '__', "
                "not a C keyword)")
    if len(name) > MAX_IDENTIFIER_LENGTH:
        return f"is {len(name)} characters long, at most {MAX_IDENTIFIER_LENGTH}; choose a shorter name"
    if "__" in name:
        return "must be a C identifier without '__' (reserved for the C implementation)"
    if name in C_KEYWORDS:
        return "must be a C identifier that is not a C or C++ keyword; choose another name"
    return None


def is_c_identifier(name: object) -> bool:
    """Whether ``name`` passes :func:`identifier_problem`."""
    return identifier_problem(name) is None


def prefix_problem(prefix: object) -> str | None:
    """Why ``prefix`` cannot prefix the generated files, targets and symbols, or None if it can.

    Parameters
    ----------
    prefix : object
        The candidate (the spec's ``name`` or ``--prefix``).

    Returns
    -------
    str or None
        A phrase that says what is wrong and how to fix it.

    """
    if isinstance(prefix, str) and len(prefix) > MAX_PREFIX_LENGTH:
        return (f"is {len(prefix)} characters long, at most {MAX_PREFIX_LENGTH} (it starts every "
                "generated name and file); choose a shorter name")
    problem = identifier_problem(prefix)
    if problem is not None:
        return problem
    prefix = str(prefix)
    folded = prefix.lower()
    if folded in RUNTIME_NAMES or folded.startswith("lpv_"):
        return ("clashes with a file or name of the C runtime or the example (lpv, lpv_*, main, "
                "lpv_runtime); choose another name")
    if folded in SYSTEM_HEADERS:
        return (f"would make {prefix}.h shadow the system header <{folded}.h>; choose another name "
                "(e.g. add a project word)")
    if folded in CMAKE_RESERVED_TARGETS or f"{folded}_example" in CMAKE_RESERVED_TARGETS:
        return f"is a target name CMake reserves ({folded}); choose another name"
    return None
