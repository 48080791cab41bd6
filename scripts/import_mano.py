#!/usr/bin/python3
"""Converts a user's own MANO right-hand pickle (MANO_RIGHT.pkl) into a `.tochhand` file.

    import_mano.py MANO_RIGHT.pkl --out mano_right.tochhand

MANO is not redistributable: the output stays with the user and is never shipped. The pickle is
read without chumpy: chumpy objects are replaced by a stand-in that keeps their pickled state.
The wrist hole is sealed with a fan around the centroid of its boundary loop, so the surface is
closed (779 vertices, 1554 triangles). MANO's `hands_mean` and `hands_components` (its PCA basis of
the articulation) are kept, so that frames may send a pose in MANO's mean pose space or as PCA
coefficients.
"""

import argparse
import os
import pickle
import sys

import numpy as np
import scipy.sparse

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tochhand  # noqa: E402

NUM_VERTICES = 778
NUM_FACES = 1538
# MANO's usual fingertip vertices: thumb, index, middle, ring, pinky.
TIP_VERTICES = (745, 317, 444, 556, 673)
EXPECTED_SHAPES = {
    "v_template": (NUM_VERTICES, 3),
    "f": (NUM_FACES, 3),
    "weights": (NUM_VERTICES, tochhand.NUM_JOINTS),
    "posedirs": (NUM_VERTICES, 3, tochhand.NUM_POSEDIRS),
    "shapedirs": (NUM_VERTICES, 3, tochhand.NUM_BETAS),
    "J_regressor": (tochhand.NUM_JOINTS, NUM_VERTICES),
    "kintree_table": (2, tochhand.NUM_JOINTS),
}


class MANOImportError(RuntimeError):
    """The input is not a usable MANO pickle."""


class ChumpyStandIn:
    """Stands in for any chumpy class; keeps the pickled state."""

    chumpy_class = "?"

    def __setstate__(self, state):
        self.state = state


_SAFE_GLOBALS = {
    ("copy_reg", "_reconstructor"), ("copyreg", "_reconstructor"),
    ("__builtin__", "object"), ("builtins", "object"), ("__builtin__", "set"),
    ("builtins", "set"), ("__builtin__", "frozenset"), ("builtins", "frozenset"),
    ("__builtin__", "complex"), ("builtins", "complex"), ("_codecs", "encode"),
}


class _Unpickler(pickle.Unpickler):
    """Loads numpy arrays, scipy.sparse matrices and chumpy stand-ins, and nothing else that
    could run code."""

    def find_class(self, module, name):
        if module == "chumpy" or module.startswith("chumpy."):
            return type(name, (ChumpyStandIn,), {"chumpy_class": "%s.%s" % (module, name)})
        if module.startswith("scipy.sparse") and hasattr(scipy.sparse, name):
            return getattr(scipy.sparse, name)
        if module == "numpy" or module.startswith("numpy.") or (module, name) in _SAFE_GLOBALS:
            return super().find_class(module, name)
        raise pickle.UnpicklingError("refusing to load %s.%s from a MANO pickle" % (module, name))


def load_pickle(path):
    with open(path, "rb") as stream:
        try:
            data = _Unpickler(stream, encoding="latin1").load()
        except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError,
                ImportError, IndexError, KeyError, UnicodeDecodeError) as error:
            raise MANOImportError("%s is not a readable MANO pickle (%s: %s)"
                                  % (path, type(error).__name__, error)) from None
    if not isinstance(data, dict):
        raise MANOImportError("%s is a pickle of %s, expected MANO's dict"
                              % (path, type(data).__name__))
    return data


def _sparse_to_dense(value):
    """Dense array of a scipy.sparse matrix, also one pickled by an old scipy."""
    try:
        return np.asarray(value.toarray())
    except (AttributeError, ValueError, TypeError):
        pass
    state = vars(value)
    shape = state.get("_shape", state.get("shape"))
    kind = {"csc": scipy.sparse.csc_matrix, "csr": scipy.sparse.csr_matrix}.get(state.get("format"))
    if kind is None or shape is None or not {"data", "indices", "indptr"} <= set(state):
        raise MANOImportError("'J_regressor' is a scipy.sparse matrix this scipy cannot read")
    return kind((state["data"], state["indices"], state["indptr"]), shape=shape).toarray()


def to_array(name, value):
    """A numpy array of a MANO value: ndarray, chumpy Ch, or scipy.sparse matrix."""
    if isinstance(value, ChumpyStandIn):
        state = getattr(value, "state", None)
        if not isinstance(state, dict) or "x" not in state:
            raise MANOImportError("'%s' is a chumpy %s expression, not a plain array; save the "
                                  "model with plain arrays" % (name, value.chumpy_class))
        return to_array(name, state["x"])
    if hasattr(value, "tocsr") or hasattr(value, "indptr"):
        return _sparse_to_dense(value)
    try:
        array = np.asarray(value)
    except (TypeError, ValueError) as error:
        raise MANOImportError("'%s' is not an array (%s)" % (name, error)) from None
    if array.dtype == object:
        raise MANOImportError("'%s' is not a numeric array (got %s)" % (name, type(value).__name__))
    return array


def mano_arrays(data):
    """The MANO keys as numpy arrays, with their shapes checked."""
    arrays = {}
    for key, expected in EXPECTED_SHAPES.items():
        if key not in data:
            raise MANOImportError("the pickle lacks MANO key '%s'" % key)
        array = to_array(key, data[key])
        if array.shape != expected:
            raise MANOImportError("MANO key '%s' has shape %s, expected %s"
                                  % (key, list(array.shape), list(expected)))
        if array.dtype.kind not in "fiub" or not np.all(np.isfinite(array.astype(np.float64))):
            raise MANOImportError("MANO key '%s' has non-numeric or non-finite values" % key)
        arrays[key] = array
    return arrays


def parents_from_kintree(kintree):
    """MANO's kintree_table [2, 16] (row 0 parents, row 1 joint ids) as parents[16]."""
    kintree = kintree.astype(np.int64)
    ids = list(kintree[1])
    if sorted(ids) != list(range(tochhand.NUM_JOINTS)):
        raise MANOImportError("kintree_table row 1 is not the joint ids 0..15: %s" % ids)
    parents = np.full(tochhand.NUM_JOINTS, -1, dtype=np.int32)
    for column, joint in enumerate(ids):
        parent = kintree[0, column]
        if joint == 0:
            continue
        if parent not in ids:
            raise MANOImportError("kintree_table gives joint %d the unknown parent %d"
                                  % (joint, parent))
        parents[joint] = parent
    return parents


def boundary_loop(faces):
    """The vertices of the single boundary loop of `faces`, in the order of its boundary edges
    (each edge a->b as a triangle uses it)."""
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edge_set = {(int(a), int(b)) for a, b in directed}
    boundary = [(a, b) for a, b in edge_set if (b, a) not in edge_set]
    if not boundary:
        raise MANOImportError("the MANO mesh has no boundary (no wrist hole to seal)")
    successor = {}
    for a, b in boundary:
        if a in successor:
            raise MANOImportError("the MANO mesh boundary is not a simple loop at vertex %d" % a)
        successor[a] = b
    start = min(successor)
    loop = [start]
    while successor[loop[-1]] != start:
        loop.append(successor[loop[-1]])
        if len(loop) > len(successor):
            raise MANOImportError("the MANO mesh boundary is not a simple loop")
    if len(loop) != len(boundary):
        raise MANOImportError("the MANO mesh has more than one boundary loop, expected one (the "
                              "wrist hole)")
    return loop


def seal(vertices, faces, per_vertex):
    """Closes the boundary loop with a fan around its centroid (one new vertex, whose per-vertex
    arrays are the mean over the rim)."""
    loop = boundary_loop(faces)
    centre = len(vertices)
    # A boundary edge a->b is used by the mesh in that direction, so the new triangle uses b->a.
    fan = [(loop[(i + 1) % len(loop)], loop[i], centre) for i in range(len(loop))]
    vertices = np.vstack([vertices, vertices[loop].mean(axis=0)])
    faces = np.vstack([faces, np.array(fan, dtype=faces.dtype)])
    per_vertex = {k: np.concatenate([v, v[loop].mean(axis=0)[None]]) for k, v in per_vertex.items()}
    return vertices, faces, per_vertex


def pca_arrays(data):
    """MANO's hands_mean [45] and hands_components [K, 45] as float32, those the pickle has."""
    out = {}
    for key, rows in (("hands_mean", None), ("hands_components", "K")):
        if key not in data:
            continue
        array = to_array(key, data[key]).astype(np.float64)
        if rows is None:
            ok = array.shape == (tochhand.NUM_ARTICULATION,)
        else:
            ok = (array.ndim == 2 and array.shape[1] == tochhand.NUM_ARTICULATION
                  and 1 <= array.shape[0] <= tochhand.NUM_ARTICULATION)
        if not ok:
            raise MANOImportError("MANO key '%s' has shape %s, expected %s"
                                  % (key, list(array.shape),
                                     "[45]" if rows is None else "[K, 45] with 1 <= K <= 45"))
        if not np.all(np.isfinite(array)):
            raise MANOImportError("MANO key '%s' has non-finite values" % key)
        out[key] = array.astype(np.float32)
    return out


def convert(data, source_name):
    arrays = mano_arrays(data)
    faces = arrays["f"].astype(np.int64)
    if faces.min() < 0 or faces.max() >= NUM_VERTICES:
        raise MANOImportError("MANO key 'f' has a vertex index outside [0, %d)" % NUM_VERTICES)
    vertices, faces, per_vertex = seal(
        arrays["v_template"].astype(np.float64), faces,
        {"weights": arrays["weights"].astype(np.float64),
         "shapedirs": arrays["shapedirs"].astype(np.float64),
         "posedirs": arrays["posedirs"].astype(np.float64)})
    problem = tochhand.edge_problems(faces, len(vertices))
    if problem:
        raise MANOImportError("the sealed MANO mesh is not closed: %s" % problem)
    if tochhand.signed_volume(vertices, faces) <= 0:
        faces = faces[:, ::-1]
    num_vertices = len(vertices)
    joint_regressor = np.hstack([arrays["J_regressor"].astype(np.float64),
                                 np.zeros((tochhand.NUM_JOINTS, 1))])
    tip_regressor = np.zeros((len(TIP_VERTICES), num_vertices))
    tip_regressor[np.arange(len(TIP_VERTICES)), TIP_VERTICES] = 1.0
    model = {
        "v_template": vertices.astype(np.float32),
        "faces": faces.astype(np.int32),
        "weights": per_vertex["weights"].astype(np.float32),
        "parents": parents_from_kintree(arrays["kintree_table"]),
        "shapedirs": per_vertex["shapedirs"].astype(np.float32),
        "joint_regressor": joint_regressor.astype(np.float32),
        "tip_regressor": tip_regressor.astype(np.float32),
        "posedirs": per_vertex["posedirs"].astype(np.float32),
        **pca_arrays(data),
        "source": "MANO right hand imported from %s by scripts/import_mano.py; wrist hole sealed "
                  "with a fan (one vertex at the rim's centroid). Not redistributable."
                  % source_name,
        "license": "MANO licence (https://mano.is.tue.mpg.de/license.html): for the licensee's "
                   "own use; do not redistribute this file.",
    }
    try:
        tochhand.validate(model)
    except tochhand.TochHandError as error:
        raise MANOImportError("the imported model breaks the .tochhand rules: %s" % error) from None
    return model


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("pickle", help="MANO_RIGHT.pkl from the MANO website")
    parser.add_argument("--out", required=True, help="the .tochhand file to write")
    args = parser.parse_args(argv)
    try:
        model = convert(load_pickle(args.pickle), os.path.basename(args.pickle))
        tochhand.write(args.out, model)
    except (OSError, MANOImportError, tochhand.TochHandError) as error:
        print("import_mano: error: %s" % error, file=sys.stderr)
        return 1
    print("wrote %s: %d vertices, %d faces" % (args.out, len(model["v_template"]),
                                              len(model["faces"])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
