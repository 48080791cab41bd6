"""Runs unittest names from tests/python; exits 77 (CTest's SKIP_RETURN_CODE) when every test
was skipped, 1 on a failure, 0 otherwise.

    /usr/bin/python3 tests/python/run_tests.py test_webxr_hand.RederiveTest
"""

import os
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def main(names):
    suite = unittest.defaultTestLoader.loadTestsFromNames(names)
    result = unittest.TextTestRunner(verbosity=2).run(suite)
    if not result.wasSuccessful():
        return 1
    if result.testsRun > 0 and len(result.skipped) == result.testsRun:
        return 77
    return 0


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit("usage: run_tests.py MODULE[.CLASS[.TEST]]...")
    sys.exit(main(sys.argv[1:]))
