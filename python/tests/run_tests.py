#!/usr/bin/python3
"""run_tests.py — the Python module's tests (python/tests/test_*.py, unittest) as one
program of scripts/run_tests.sh: prints SKIP lines for skipped tests and closes with the
tally line "test_python: P passed, F failed" (P, F counted in test methods).

The library tested is $TRIWAVE_LIBRARY, else $B/libtriwave.so.0 (B = build), so `make asan`
tests its own build; an ASan-instrumented library is loaded by re-running this program
with the ASan runtime preloaded (Python itself is not instrumented)."""

import os
import subprocess
import sys
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.abspath(os.environ.get("TW_REPO_ROOT") or os.path.join(HERE, os.pardir, os.pardir))


def _asan_reexec(lib):
    """Re-runs this program with libasan preloaded when lib needs it (once)."""
    if os.environ.get("TW_PY_ASAN_REEXEC"):
        return
    try:
        with open(lib, "rb") as f:
            needs = b"libasan.so" in f.read()
    except OSError:
        return
    if not needs:
        return
    rt = subprocess.run(["cc", "-print-file-name=libasan.so"], capture_output=True,
                        text=True).stdout.strip()
    env = dict(os.environ, TW_PY_ASAN_REEXEC="1", LD_PRELOAD=rt,
               ASAN_OPTIONS="detect_leaks=0:" + os.environ.get("ASAN_OPTIONS", ""))
    os.execve(sys.executable, [sys.executable] + sys.argv, env)


def main():
    os.environ.setdefault("TRIWAVE_LIBRARY", os.path.join(
        REPO, os.environ.get("B", "build"), "libtriwave.so.0"))
    _asan_reexec(os.environ["TRIWAVE_LIBRARY"])
    sys.path.insert(0, HERE)
    suite = unittest.defaultTestLoader.discover(HERE, pattern="test_*.py", top_level_dir=HERE)
    result = unittest.TextTestRunner(stream=sys.stdout, verbosity=2).run(suite)
    for test, reason in result.skipped:
        print("SKIP %s: %s" % (test.id(), reason))
    failed = len(result.failures) + len(result.errors) + len(result.unexpectedSuccesses)
    passed = result.testsRun - failed - len(result.skipped)
    try:
        import twtest
        twtest.cleanup()
    except ImportError:
        pass
    print("test_python: %d passed, %d failed" % (passed, failed))
    return 0 if failed == 0 and result.testsRun > 0 else 1


if __name__ == "__main__":
    sys.exit(main())
