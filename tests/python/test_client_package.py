"""clients/ as an installable package: `pip install ./clients` into a virtual environment that
sees Debian's python3-zmq and python3-msgpack, then the module and its command are used from
there.

The machine that runs the tests has no package index, so pip is pointed at the wheels that
Debian's python3-venv ships (setuptools and wheel, the build's only requirements); the
dependencies themselves must be satisfied by Debian's packages, never downloaded.
"""

import os
import shutil
import subprocess
import tempfile
import unittest

import helpers

PYTHON = "/usr/bin/python3"
DEBIAN_WHEELS = "/usr/share/python-wheels"


class ClientPackageTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="toch-client-")
        # Install from a copy, so that the build leaves nothing in the source tree.
        shutil.copytree(os.path.join(helpers.REPO, "clients"), os.path.join(cls.tmp, "clients"),
                        ignore=shutil.ignore_patterns("__pycache__", "build", "*.egg-info"))
        cls.venv = os.path.join(cls.tmp, "venv")
        subprocess.run([PYTHON, "-m", "venv", "--system-site-packages", cls.venv], check=True)
        env = dict(os.environ, PIP_NO_INDEX="1", PIP_FIND_LINKS=DEBIAN_WHEELS,
                   PIP_DISABLE_PIP_VERSION_CHECK="1")
        cls.install = subprocess.run(
            [os.path.join(cls.venv, "bin", "pip"), "install", "./clients"], cwd=cls.tmp, env=env,
            capture_output=True, text=True)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def python(self, code):
        # Run outside the repository, so that only the installed copy can be imported.
        return subprocess.run([os.path.join(self.venv, "bin", "python"), "-c", code],
                              cwd=self.tmp, capture_output=True, text=True, check=True).stdout

    def test_installs_with_debians_dependencies(self):
        self.assertEqual(self.install.returncode, 0, self.install.stdout + self.install.stderr)
        self.assertIn("Successfully installed toch-client-", self.install.stdout)
        # pyzmq and msgpack were satisfied by Debian's packages, not installed into the venv.
        self.assertNotIn("pyzmq-", self.install.stdout.split("Successfully installed")[-1])
        self.assertNotIn("msgpack-", self.install.stdout.split("Successfully installed")[-1])

    def test_imports_the_installed_module(self):
        self.assertEqual(self.install.returncode, 0, self.install.stderr)
        location = self.python("import toch_client; print(toch_client.__file__)").strip()
        self.assertTrue(location.startswith(os.path.join(self.venv, "lib")), location)
        message = self.python(
            "import toch_client; m = toch_client.frame_message('s', 3, 10, {}, 'mug', "
            "(1, 0, 0, 0), (0, 0, 0)); print(m['v'], m['seq'], len(m['hand']['pose']))")
        self.assertEqual(message.split(), ["1", "3", "48"])

    def test_installs_the_command(self):
        self.assertEqual(self.install.returncode, 0, self.install.stderr)
        command = os.path.join(self.venv, "bin", "toch-client")
        result = subprocess.run([command, "--help"], cwd=self.tmp, capture_output=True, text=True)
        self.assertEqual(result.returncode, 0, result.stderr)
        self.assertIn("frames_jsonl", result.stdout)


if __name__ == "__main__":
    unittest.main()
