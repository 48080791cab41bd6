"""A MANO-like hand model that the tests build themselves (never MANO's own data).

It is the embedded hand made into another model the way a user's MANO differs from it:
  - another topology: every triangle split in four (4627 vertices, 9256 triangles);
  - another shape: the template is the embedded hand at betas (1.5, -1, 1, 0.5, 1.5, 1, -1,
    0.5, 1, 0.5), with other bone lengths, palm width and girth;
  - MANO's origin: the wrist at (0.0957, 0.0064, 0.0062) m rather than at the origin, so
    that `trans` at MANO's origin and at the wrist differ;
  - pose correctives (`posedirs`), a mean pose (`hands_mean`) and a PCA basis
    (`hands_components`, 45 orthonormal rows).

    /usr/bin/python3 tests/python/mano_like_hand.py OUT.tochhand
"""

import os
import sys

import numpy as np

import helpers  # noqa: F401  (puts scripts/ on the path)
import tochhand

WRIST = np.array([0.0957, 0.0064, 0.0062])
BETAS = np.array([1.5, -1.0, 1.0, 0.5, 1.5, 1.0, -1.0, 0.5, 1.0, 0.5])
DEFAULT_HAND = os.path.join(helpers.REPO, "data", "hand", "webxr_right.tochhand")


def subdivide(faces, num_vertices):
    """Splits every triangle in four. Returns (faces, edges): `edges[i]` holds the two vertices
    whose midpoint is new vertex `num_vertices + i`."""
    index = {}
    edges = []

    def midpoint(a, b):
        key = (min(a, b), max(a, b))
        if key not in index:
            index[key] = num_vertices + len(edges)
            edges.append(key)
        return index[key]

    out = []
    for a, b, c in faces:
        ab, bc, ca = midpoint(a, b), midpoint(b, c), midpoint(c, a)
        out += [(a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca)]
    return np.array(out, dtype=np.int32), np.array(edges, dtype=np.int64)


def build():
    base = tochhand.read(DEFAULT_HAND)
    v = np.asarray(base["v_template"], np.float64) + np.asarray(base["shapedirs"], np.float64) @ BETAS
    faces, edges = subdivide(np.asarray(base["faces"]), len(v))

    def extend(array):
        array = np.asarray(array, np.float64)
        return np.concatenate([array, 0.5 * (array[edges[:, 0]] + array[edges[:, 1]])])

    template = extend(v) + WRIST
    model = {
        "v_template": template.astype(np.float32),
        "faces": faces,
        "weights": extend(base["weights"]).astype(np.float32),
        "parents": np.asarray(base["parents"], np.int32),
        "shapedirs": extend(base["shapedirs"]).astype(np.float32),
    }
    pad = np.zeros((tochhand.NUM_JOINTS, len(edges)))
    model["joint_regressor"] = np.concatenate(
        [np.asarray(base["joint_regressor"], np.float64), pad], axis=1).astype(np.float32)
    model["tip_regressor"] = np.concatenate(
        [np.asarray(base["tip_regressor"], np.float64), pad[:tochhand.NUM_TIPS]],
        axis=1).astype(np.float32)
    # Smooth pose correctives of a millimetre or two per radian, as MANO's are in size.
    x = template - WRIST
    phases = np.arange(tochhand.NUM_POSEDIRS) * 0.37
    posedirs = np.zeros((len(template), 3, tochhand.NUM_POSEDIRS))
    for axis in range(3):
        posedirs[:, axis, :] = 0.0015 * np.sin(25.0 * x[:, [axis]] + 40.0 * x[:, [(axis + 1) % 3]]
                                               + phases[None, :] + axis)
    model["posedirs"] = posedirs.astype(np.float32)
    rng = np.random.default_rng(20)
    mean = np.zeros((tochhand.NUM_JOINTS - 1, 3))
    mean[:, 2] = 0.15  # A slightly curled mean hand, as MANO's.
    model["hands_mean"] = mean.reshape(-1).astype(np.float32)
    q, _ = np.linalg.qr(rng.standard_normal((tochhand.NUM_ARTICULATION, tochhand.NUM_ARTICULATION)))
    model["hands_components"] = q.T.astype(np.float32)
    model["source"] = "MANO-like test hand, derived from the embedded WebXR hand"
    model["license"] = "MIT (as data/hand/LICENSE-webxr-hand.md)"
    return model


def write(path):
    tochhand.write(path, build())
    return path


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: mano_like_hand.py OUT.tochhand")
    write(sys.argv[1])
    print("wrote", sys.argv[1])
