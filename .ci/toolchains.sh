#!/usr/bin/env bash
# Sourced by .ci/run and .ci/newest: the system toolchains the tests use.
# C toolchains the tests compile with: gcc (present), clang, cppcheck, valgrind; the Cortex-M4 cross
# compiler and QEMU for the processor-in-the-loop test (the bare-metal harness needs no C library). Tests that need a missing tool skip with a message.
if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
  need=""
  for tool in clang cppcheck arm-none-eabi-gcc qemu-system-arm valgrind; do
    command -v "$tool" >/dev/null 2>&1 || need=1
  done
  # clang's sanitizer runtime (libclang-rt-dev) is only a recommendation of clang: without it the
  # ASan/UBSan fuzz tests under clang skip.
  if command -v clang >/dev/null 2>&1; then
    probe=$(mktemp -d)
    echo 'int main(void) { return 0; }' > "$probe/t.c"
    clang -fsanitize=address,undefined "$probe/t.c" -o "$probe/t" >/dev/null 2>&1 || need=1
    rm -rf "$probe"
  fi
  if [ -n "$need" ]; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      clang cppcheck gcc-arm-none-eabi qemu-system-arm valgrind >/dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends libclang-rt-dev >/dev/null \
      || echo "ci: libclang-rt-dev not available: the clang sanitizer tests will skip"
  fi
fi
