"""Synthetic MANO pickles with the object layout of MPI's MANO_RIGHT.pkl and MANO_LEFT.pkl.

MPI's files are Python 2 pickles (protocol 2) of a dict: `shapedirs` is a
`chumpy.reordering.Select` over a `chumpy.ch.Ch`, `J_regressor` a `scipy.sparse.csc_matrix`,
the other arrays numpy arrays or chumpy objects. The arrays here have MANO's shapes and are
synthetic (never MANO's data): a sphere of 778 vertices with one 16-vertex hole at the wrist,
skinned to a skeleton laid out as MANO's rest hand (fingers along -x, palm towards -y, the thumb
on +z for a right hand). The left model is the right one mirrored in x with shape and pose blend
shapes, mean pose and PCA basis of its own, as MPI's left model is not the mirror of the right.

    plain = mano_arrays("left")     # the plain arrays, what chumpy's `.r` gives for each key
    data = as_mpi_pickles(plain)    # the same values in MPI's object layout
    blob = pickled(data)            # bytes, with chumpy's module and class names
"""

import pickle
import sys
import types

import numpy as np
import scipy.sparse
import scipy.spatial

NUM_VERTICES = 778
NUM_SHAPE_SPACE = 16  # the Ch that `shapedirs` selects its 10 components from
PARENTS = [-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14]

# The rest skeleton of the right hand (m): wrist, index, middle, pinky, ring, thumb (MANO order).
RIGHT_JOINTS = np.array([
    [0.040, 0.0, 0.0],
    [0.000, 0.0, 0.016], [-0.012, 0.0, 0.016], [-0.022, 0.0, 0.016],
    [0.000, 0.0, 0.005], [-0.013, 0.0, 0.005], [-0.024, 0.0, 0.005],
    [0.004, 0.0, -0.017], [-0.006, 0.0, -0.017], [-0.014, 0.0, -0.017],
    [0.002, 0.0, -0.006], [-0.010, 0.0, -0.006], [-0.020, 0.0, -0.006],
    [0.028, -0.010, 0.020], [0.016, -0.016, 0.030], [0.006, -0.020, 0.036],
])
# MANO's fingertip vertices (thumb, index, middle, ring, pinky) and where they sit on the sphere.
TIP_VERTICES = (745, 317, 444, 556, 673)
RIGHT_TIP_DIRECTIONS = np.array([[-0.2, -0.45, 0.87], [-0.95, 0.0, 0.3], [-1.0, 0.0, 0.1],
                                 [-0.97, 0.0, -0.12], [-0.9, 0.0, -0.4]])
CHUMPY_MODULES = ("chumpy", "chumpy.ch", "chumpy.ch_ops", "chumpy.reordering")


class FakeChumpy:
    """Pickles as a chumpy object does: its attributes, with chumpy's own bookkeeping, are its
    state (chumpy's `__getstate__` is its `__dict__` less the caches)."""

    def __init__(self, **attributes):
        self.__dict__.update(attributes)

    def __getstate__(self):
        state = {"_dirty_vars": set(), "_itr": None, "_depends_on_deps": {},
                 "_make_dense": False, "_make_sparse": False}
        state.update(self.__dict__)
        return state


def _chumpy_class(module, name):
    return type(name, (FakeChumpy,), {"__module__": module, "__qualname__": name})


CHUMPY_CLASSES = {
    "%s.%s" % (module, name): _chumpy_class(module, name)
    for module, name in [("chumpy.ch", "Ch"), ("chumpy.ch", "MatVecMult"),
                         ("chumpy.reordering", "Select"), ("chumpy.reordering", "Reshape"),
                         ("chumpy.reordering", "transpose"), ("chumpy.reordering", "Concatenate"),
                         ("chumpy.ch_ops", "add"), ("chumpy.ch_ops", "subtract"),
                         ("chumpy.ch_ops", "multiply"), ("chumpy.ch_ops", "divide"),
                         ("chumpy.ch_ops", "negative"), ("chumpy.ch_ops", "dot"),
                         ("chumpy.ch_ops", "sin")]
}


def chumpy(name, **attributes):
    """A stand-in object of chumpy class `name` (e.g. "chumpy.reordering.Select")."""
    return CHUMPY_CLASSES[name](**attributes)


def Ch(x):
    return chumpy("chumpy.ch.Ch", x=np.asarray(x, dtype=np.float64))


def pickled(data):
    """`data` pickled with protocol 2, its stand-ins under chumpy's module and class names; the
    chumpy modules exist only while pickling."""
    modules = {name: types.ModuleType(name) for name in CHUMPY_MODULES}
    for cls in CHUMPY_CLASSES.values():
        setattr(modules[cls.__module__], cls.__name__, cls)
    saved = {name: sys.modules.get(name) for name in modules}
    sys.modules.update(modules)
    try:
        return pickle.dumps(data, protocol=2)
    finally:
        for name, module in saved.items():
            if module is None:
                del sys.modules[name]
            else:
                sys.modules[name] = module


def synthetic_mesh():
    """A sphere (radius 5 cm) of 778 vertices and 1538 counter-clockwise triangles with one
    16-vertex hole around +x, MANO's fingertip vertices placed as a right hand's."""
    ring = [[np.sin(0.3) * np.cos(a), np.sin(0.3) * np.sin(a), np.cos(0.3)]
            for a in np.linspace(0, 2 * np.pi, 16, endpoint=False)]
    rest = []
    # A Fibonacci lattice over the whole sphere, of which 762 points lie below the hole's rim.
    for i in range(835):
        z = 1 - 2 * (i + 0.5) / 835
        a = i * np.pi * (3 - np.sqrt(5))
        if z < np.cos(0.6):
            r = np.sqrt(1 - z * z)
            rest.append([r * np.cos(a), r * np.sin(a), z])
    points = np.array([[0, 0, 1]] + ring + rest) * 0.05
    faces = scipy.spatial.ConvexHull(points).simplices
    normals = np.cross(points[faces[:, 1]] - points[faces[:, 0]],
                       points[faces[:, 2]] - points[faces[:, 0]])
    inward = np.einsum("ij,ij->i", normals, points[faces].mean(axis=1)) < 0
    faces[inward] = faces[inward][:, ::-1]
    faces = faces[~np.any(faces == 0, axis=1)] - 1
    # The rotation (x, y, z) -> (z, y, -x) takes the hole from +z to +x, the wrist's side.
    vertices = points[1:][:, [2, 1, 0]] * [1, 1, -1]
    # Relabel so that each fingertip vertex is the one nearest its place.
    label = np.arange(NUM_VERTICES)
    for tip, direction in zip(TIP_VERTICES, RIGHT_TIP_DIRECTIONS):
        target = 0.05 * direction / np.linalg.norm(direction)
        order = np.argsort(np.linalg.norm(vertices[label] - target, axis=1))
        nearest = next(int(v) for v in order if v not in TIP_VERTICES or v == tip)
        label[[tip, nearest]] = label[[nearest, tip]]
    new_index = np.argsort(label)
    return vertices[label], new_index[faces]


def _affine_regressor(vertices, targets, rng, per_row=8):
    """Rows of affine weights (each summing to 1) over a few vertices, reproducing `targets`."""
    regressor = np.zeros((len(targets), len(vertices)))
    for row, target in enumerate(targets):
        chosen = rng.choice(len(vertices), per_row, replace=False)
        A = np.vstack([vertices[chosen].T, np.ones(per_row)])
        regressor[row, chosen] = A.T @ np.linalg.solve(A @ A.T, np.append(target, 1.0))
    return regressor


def mano_arrays(side="right", seed=3):
    """The plain arrays of a synthetic MANO file of `side`, keyed as MPI's pickle."""
    rng = np.random.default_rng(seed)
    vertices, faces = synthetic_mesh()
    joints = RIGHT_JOINTS.copy()
    distance = np.linalg.norm(vertices[:, None] - joints[None], axis=2)
    weights = 1.0 / (1e-4 + distance ** 2) ** 2
    weights /= weights.sum(axis=1, keepdims=True)
    hands_mean = rng.normal(0, 0.05, 45)
    hands_mean[2:36:3] += 0.35  # joints 1-12 flex about +z, towards the palm (-y)
    arrays = {
        "v_template": vertices,
        "f": faces.astype(np.uint32),
        "weights": weights,
        "posedirs": rng.normal(0, 1e-4, (NUM_VERTICES, 3, 135)),
        "shape_space": rng.normal(0, 1e-3, (NUM_VERTICES, 3, NUM_SHAPE_SPACE)),
        "J_regressor": _affine_regressor(vertices, joints, rng),
        "kintree_table": np.array([[4294967295] + PARENTS[1:], list(range(16))], dtype=np.int64),
        "hands_components": rng.normal(size=(45, 45)),
        "hands_mean": hands_mean,
        "hands_coeffs": rng.normal(0, 0.5, (1554, 45)),
    }
    if side == "left":
        # MPI's left model: its own fit, near the mirrored right one but not equal to it. The
        # triangles keep the right file's order, so they wind inwards on the mirrored surface.
        left_rng = np.random.default_rng(seed + 100)
        arrays["v_template"] = vertices * [-1, 1, 1] + left_rng.normal(0, 2e-4, vertices.shape)
        arrays["posedirs"] = left_rng.normal(0, 1e-4, arrays["posedirs"].shape)
        arrays["shape_space"] = left_rng.normal(0, 1e-3, arrays["shape_space"].shape)
        mean = hands_mean.reshape(15, 3) * [1, -1, -1]
        arrays["hands_mean"] = (mean + left_rng.normal(0, 0.02, mean.shape)).ravel()
        arrays["hands_components"] = left_rng.normal(size=(45, 45))
        arrays["J_regressor"] = _affine_regressor(arrays["v_template"],
                                                  joints * [-1, 1, 1], left_rng)
    arrays["shapedirs"] = arrays["shape_space"][:, :, :10]
    arrays["J"] = arrays["J_regressor"] @ arrays["v_template"]
    return arrays


def as_mpi_pickles(plain):
    """The values of `plain` in the object layout of MPI's files."""
    shape_space = plain["shape_space"]
    idxs = np.arange(shape_space.size).reshape(shape_space.shape)[:, :, :10].ravel()
    return {
        "v_template": plain["v_template"],
        "f": plain["f"],
        "weights": Ch(plain["weights"]),
        "posedirs": plain["posedirs"],
        "shapedirs": chumpy("chumpy.reordering.Select", a=Ch(shape_space), idxs=idxs,
                            preferred_shape=(NUM_VERTICES, 3, 10)),
        "J_regressor": scipy.sparse.csc_matrix(plain["J_regressor"]),
        "kintree_table": plain["kintree_table"],
        "J": plain["J"],
        "bs_style": "lbs",
        "bs_type": "lrotmin",
        "hands_components": plain["hands_components"],
        "hands_mean": plain["hands_mean"],
        "hands_coeffs": plain["hands_coeffs"],
    }


def synthetic_mano(side="right", drop=None, reshape=None):
    """A synthetic MANO dict in MPI's layout; `drop` removes a key, `reshape=(key, shape)`
    replaces a key by zeros of another shape."""
    data = as_mpi_pickles(mano_arrays(side))
    if drop:
        del data[drop]
    if reshape:
        key, shape = reshape
        data[key] = np.zeros(shape)
    return data
