"""The C++ posing of imported MANO files (`toch hand export`, TOCH_BIN) against an independent
numpy implementation of MANO's equations applied to the pickle's own arrays: right hands with the
right file, left hands with the left file (posed directly, no mirroring), random poses, shapes and
translations.
"""

import json
import os
import subprocess
import tempfile
import unittest

import numpy as np
import scipy.linalg

import helpers
import import_mano
from mano_like import PARENTS, mano_arrays, pickled, synthetic_mano

TOCH = os.environ.get("TOCH_BIN", os.path.join(helpers.REPO, "build", "apps", "toch"))
TOLERANCE_M = 1e-5
NUM_TRIALS = 6
SEED = 17


def rotation(axis_angle):
    """exp of the skew-symmetric matrix of `axis_angle` (the matrix exponential, not Rodrigues'
    closed form)."""
    x, y, z = axis_angle
    return scipy.linalg.expm(np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]]))


def mano_vertices(plain, pose, betas, trans):
    """MANO's 778 posed vertices: shape and pose blend shapes, the joints regressed from the
    shaped template, linear blend skinning, then `trans`."""
    shaped = plain["v_template"] + np.einsum("vab,b->va", plain["shapedirs"], betas)
    joints = plain["J_regressor"] @ shaped
    rotations = [rotation(pose[3 * k:3 * k + 3]) for k in range(16)]
    features = np.concatenate([(rotations[k] - np.eye(3)).ravel() for k in range(1, 16)])
    shaped = shaped + np.einsum("vap,p->va", plain["posedirs"], features)
    world = []
    for k in range(16):
        local = np.eye(4)
        local[:3, :3] = rotations[k]
        local[:3, 3] = joints[k] - (joints[PARENTS[k]] if k else 0.0)
        world.append(local if k == 0 else world[PARENTS[k]] @ local)
    posed = np.zeros_like(shaped)
    for k in range(16):
        moved = (shaped - joints[k]) @ world[k][:3, :3].T + world[k][:3, 3]
        posed += plain["weights"][:, k:k + 1] * moved
    return posed + trans


def read_obj_vertices(path):
    with open(path) as stream:
        return np.array([[float(x) for x in line.split()[1:4]] for line in stream
                         if line.startswith("v ")])


class MANOPosingTest(unittest.TestCase):
    def setUp(self):
        self.directory = tempfile.TemporaryDirectory()
        self.addCleanup(self.directory.cleanup)

    def path(self, name):
        return os.path.join(self.directory.name, name)

    def import_side(self, side):
        pkl = self.path("MANO_%s.pkl" % side.upper())
        with open(pkl, "wb") as stream:
            stream.write(pickled(synthetic_mano(side)))
        out = self.path("mano_%s.tochhand" % side)
        self.assertEqual(import_mano.main([pkl, "--out", out]), 0)
        return out

    def exported(self, model, side, pose, betas, trans):
        with open(self.path("params.json"), "w") as stream:
            json.dump({"pose": list(pose), "betas": list(betas), "trans": list(trans),
                       "side": side}, stream)
        subprocess.run([TOCH, "hand", "export", "--params", self.path("params.json"), "--model",
                        model, "--out", self.path("posed.obj")], check=True,
                       capture_output=True, text=True)
        return read_obj_vertices(self.path("posed.obj"))[:778]

    def test_each_side_poses_as_mano_poses_its_own_file(self):
        rng = np.random.default_rng(SEED)
        models = {side: self.import_side(side) for side in ("right", "left")}
        right = mano_arrays("right")
        for side, model in models.items():
            plain = mano_arrays(side)
            for trial in range(NUM_TRIALS):
                pose = rng.normal(0, 0.6, 48)
                betas = rng.normal(0, 1.0, 10)
                trans = rng.normal(0, 0.1, 3)
                got = self.exported(model, side, pose, betas, trans)
                want = mano_vertices(plain, pose, betas, trans)
                error = np.abs(got - want).max()
                self.assertLess(error, TOLERANCE_M, "%s trial %d" % (side, trial))
                if side == "left":
                    # The right file mirrored is another hand: the left file is what was posed.
                    mirrored = mano_vertices(right, (pose.reshape(16, 3) * [1, -1, -1]).ravel(),
                                             betas, trans * [-1, 1, 1]) * [-1, 1, 1]
                    self.assertGreater(np.abs(got - mirrored).max(), 1e-3)


if __name__ == "__main__":
    unittest.main()
