#!/usr/bin/python3
"""Converts a user's own MANO pickle (MANO_RIGHT.pkl or MANO_LEFT.pkl) into a `.tochhand` file.

    import_mano.py MANO_RIGHT.pkl --out mano_right.tochhand
    import_mano.py MANO_LEFT.pkl --out mano_left.tochhand [--side left]

MANO is not redistributable: the output stays with the user and is never shipped. The pickle is
read as MPI distributes it (a Python 2 pickle) without chumpy: each chumpy object (`shapedirs` is
a `chumpy.reordering.Select`) is evaluated from its pickled state as chumpy's `.r` would compute
it. The side is read from the geometry (on which side of the fingers the thumb lies, seen from
the palm) and checked against `--side` when given; a left file is kept as MANO's own left model,
with a `side` record. The wrist hole is sealed with a fan around the centroid of its boundary
loop, so the surface is closed (779 vertices, 1554 triangles). MANO's `hands_mean` and
`hands_components` (its PCA basis of the articulation) are kept, so that frames may send a pose
in MANO's mean pose space or as PCA coefficients.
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
# The distal joint that carries each fingertip vertex, in the same order.
TIP_JOINTS = (15, 3, 6, 12, 9)
WRIST, INDEX_KNUCKLE, MIDDLE_KNUCKLE, PINKY_KNUCKLE, RING_KNUCKLE = 0, 1, 4, 7, 10
THUMB_JOINTS = (13, 14, 15)
# A cue for the palm's side is used when it lies this far off the palm plane (metres).
MIN_PALM_CUE_M = 2e-3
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
    """Stands in for any chumpy class; keeps the pickled state (the object's attributes)."""

    chumpy_class = "?"

    def __setstate__(self, state):
        self.state = state


class _Node:
    """A chumpy object being evaluated: its attributes, read with the names of the MANO key and
    the path to this object in errors."""

    def __init__(self, stand_in, where, memo):
        self.stand_in = stand_in
        self.where = where
        self.memo = memo
        self.state = getattr(stand_in, "state", None)
        if not isinstance(self.state, dict):
            raise MANOImportError("'%s' is a chumpy %s without pickled attributes"
                                  % (where, stand_in.chumpy_class))

    def has(self, name):
        return name in self.state

    def term(self, name, *default):
        """A plain attribute (chumpy's `terms`: indices, shapes, axes)."""
        if name in self.state:
            return self.state[name]
        if default:
            return default[0]
        raise MANOImportError("'%s' is a chumpy %s that lacks its '%s'"
                              % (self.where, self.stand_in.chumpy_class, name))

    def child(self, name):
        """The value of a differentiable input (chumpy's `dterms`), itself evaluated."""
        return evaluate(self.term(name), "%s.%s" % (self.where, name), self.memo)


def _mat_vec_mult(node):
    vec = node.child("vec")
    result = np.asarray(node.term("mtx").dot(vec.reshape(-1, 1))).ravel()
    return result.reshape(-1, vec.shape[1]) if vec.ndim > 1 and vec.shape[1] > 1 else result


def _select(node):
    result = node.child("a").ravel()[np.asarray(node.term("idxs"))]
    return result.reshape(node.term("preferred_shape")) if node.has("preferred_shape") else result


# The chumpy classes the importer evaluates, by module and name, each computing what chumpy's
# `compute_r` does from the object's pickled attributes. A plain `Ch` holds its array in `x`;
# an operation holds its inputs under the names of chumpy's `dterms` and its parameters under
# those of its `terms` (`Concatenate` lists its inputs in its own `dterms` attribute).
CHUMPY_RULES = {
    "chumpy.ch.Ch": lambda n: n.child("x"),
    "chumpy.ch.MatVecMult": _mat_vec_mult,
    "chumpy.reordering.Select": _select,
    "chumpy.reordering.Reshape": lambda n: n.child("a").reshape(n.term("newshape")),
    "chumpy.reordering.transpose": lambda n: np.transpose(n.child("a"), n.term("axes", None)),
    "chumpy.reordering.Concatenate":
        lambda n: np.concatenate([n.child(name) for name in n.term("dterms")],
                                 axis=n.term("axis")),
    "chumpy.ch_ops.add": lambda n: n.child("a") + n.child("b"),
    "chumpy.ch_ops.subtract": lambda n: n.child("a") - n.child("b"),
    "chumpy.ch_ops.multiply": lambda n: n.child("a") * n.child("b"),
    "chumpy.ch_ops.divide": lambda n: n.child("x1") / n.child("x2"),
    "chumpy.ch_ops.negative": lambda n: -n.child("x"),
    "chumpy.ch_ops.dot": lambda n: n.child("a").dot(n.child("b")),
}


def evaluate(value, where, memo):
    """The numpy value of `value` (an array, a scalar, a scipy.sparse matrix or a chumpy object,
    which is evaluated as chumpy would); `where` names it in errors, `memo` holds the objects
    already evaluated (a pickle shares objects between expressions)."""
    if not isinstance(value, ChumpyStandIn):
        if hasattr(value, "tocsr") or hasattr(value, "indptr"):
            return _sparse_to_dense(where, value)
        return np.asarray(value)
    key = id(value)
    if key in memo:
        if memo[key] is None:
            raise MANOImportError("'%s' is a chumpy %s that depends on itself"
                                  % (where, value.chumpy_class))
        return memo[key]
    rule = CHUMPY_RULES.get(value.chumpy_class)
    if rule is None:
        raise MANOImportError(
            "'%s' is a chumpy %s, which this importer does not evaluate (it evaluates %s); save "
            "the model with plain numpy arrays" % (where, value.chumpy_class,
                                                   ", ".join(sorted(CHUMPY_RULES))))
    memo[key] = None
    try:
        result = np.asarray(rule(_Node(value, where, memo)), dtype=np.float64)
    except (ValueError, IndexError, TypeError, AttributeError) as error:
        raise MANOImportError("'%s' is a chumpy %s whose pickled attributes do not evaluate "
                              "(%s: %s)" % (where, value.chumpy_class, type(error).__name__,
                                            error)) from None
    memo[key] = result
    return result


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


def _sparse_to_dense(where, value):
    """Dense array of a scipy.sparse matrix, also one pickled by an old scipy."""
    try:
        return np.asarray(value.toarray())
    except (AttributeError, ValueError, TypeError):
        pass
    state = vars(value)
    shape = state.get("_shape", state.get("shape"))
    kind = {"csc": scipy.sparse.csc_matrix, "csr": scipy.sparse.csr_matrix}.get(state.get("format"))
    if kind is None or shape is None or not {"data", "indices", "indptr"} <= set(state):
        raise MANOImportError("'%s' is a scipy.sparse matrix this scipy cannot read" % where)
    return kind((state["data"], state["indices"], state["indptr"]), shape=shape).toarray()


def to_array(name, value):
    """A numpy array of a MANO value: ndarray, scipy.sparse matrix, or chumpy object (evaluated)."""
    try:
        array = evaluate(value, name, {})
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


def _rigid_mean_pose_tips(joints, parents, hands_mean, tips):
    """The fingertip vertices `tips` [5, 3] moved rigidly with their distal joints when MANO's
    mean articulation `hands_mean` bends the rest skeleton `joints` (no skinning)."""
    rotations = tochhand.rodrigues(np.concatenate([np.zeros(3), hands_mean]))
    world_r = [np.eye(3)] * tochhand.NUM_JOINTS
    world_t = [joints[0]] * tochhand.NUM_JOINTS
    for k in range(1, tochhand.NUM_JOINTS):
        parent = parents[k]
        world_r[k] = world_r[parent] @ rotations[k]
        world_t[k] = world_r[parent] @ (joints[k] - joints[parent]) + world_t[parent]
    return np.array([world_r[k] @ (tip - joints[k]) + world_t[k]
                     for tip, k in zip(tips, TIP_JOINTS)])


def infer_side(v_template, joints, parents, hands_mean=None):
    """("right" or "left", the cue used) from MANO's rest geometry.

    The side of a hand is its chirality. With the fingers' direction `f` (wrist to middle
    knuckle), the palm's normal `n` (out of the palm) and the thumb's side `t` (pinky knuckle to
    index knuckle), a right hand has `t` along `f × n`, a left hand against it. The palm is the
    side the fingers curl to: `n` is the mean displacement of the four fingertips off the palm
    plane when MANO's mean articulation `hands_mean` (a relaxed, flexed hand) bends the skeleton.
    Without `hands_mean`, it is the side of the palm plane the thumb (joints 13-15 and its tip)
    lies on.
    """
    palm = joints[[WRIST, INDEX_KNUCKLE, MIDDLE_KNUCKLE, PINKY_KNUCKLE, RING_KNUCKLE]]
    centre = palm.mean(axis=0)
    normal = np.linalg.svd(palm - centre)[2][2]
    tips = v_template[list(TIP_VERTICES)]
    if hands_mean is not None:
        moved = _rigid_mean_pose_tips(joints, parents, hands_mean, tips)
        offset = float(np.mean((moved[1:] - tips[1:]) @ normal))
        cue, what = "the fingers' curl in MANO's mean pose", "the curled fingertips move"
    else:
        thumb = np.vstack([joints[list(THUMB_JOINTS)], tips[:1]])
        offset = float(np.mean((thumb - centre) @ normal))
        cue, what = "the thumb's side of the palm", "the thumb lies"
    if abs(offset) < MIN_PALM_CUE_M:
        raise MANOImportError("cannot tell the side of the hand from its geometry (%s only %.1f "
                              "mm off the palm plane); pass --side right or --side left"
                              % (what, 1e3 * abs(offset)))
    palm_normal = normal if offset > 0 else -normal
    fingers = joints[MIDDLE_KNUCKLE] - joints[WRIST]
    thumb_side = joints[INDEX_KNUCKLE] - joints[PINKY_KNUCKLE]
    chirality = float(np.cross(fingers, palm_normal) @ thumb_side)
    return ("right" if chirality > 0 else "left"), cue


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


def convert(data, source_name, side=None):
    """The `.tochhand` model of MANO's pickled dict `data`. `side` ("right", "left" or None) is
    checked against the side the geometry shows."""
    arrays = mano_arrays(data)
    faces = arrays["f"].astype(np.int64)
    if faces.min() < 0 or faces.max() >= NUM_VERTICES:
        raise MANOImportError("MANO key 'f' has a vertex index outside [0, %d)" % NUM_VERTICES)
    pca = pca_arrays(data)
    parents = parents_from_kintree(arrays["kintree_table"])
    v_template = arrays["v_template"].astype(np.float64)
    found, cue = infer_side(v_template, arrays["J_regressor"].astype(np.float64) @ v_template,
                            parents, pca["hands_mean"].astype(np.float64)
                            if "hands_mean" in pca else None)
    if side is not None and side != found:
        raise MANOImportError("%s is a %s hand (from %s), but --side says %s; pass the file of "
                              "the side you mean, or leave --side out"
                              % (source_name, found, cue, side))
    vertices, faces, per_vertex = seal(
        v_template, faces,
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
        "parents": parents,
        "shapedirs": per_vertex["shapedirs"].astype(np.float32),
        "joint_regressor": joint_regressor.astype(np.float32),
        "tip_regressor": tip_regressor.astype(np.float32),
        "posedirs": per_vertex["posedirs"].astype(np.float32),
        **pca,
        "source": "MANO %s hand imported from %s by scripts/import_mano.py (side from %s); "
                  "wrist hole sealed with a fan (one vertex at the rim's centroid). Not "
                  "redistributable." % (found, source_name, cue),
        "license": "MANO licence (https://mano.is.tue.mpg.de/license.html): for the licensee's "
                   "own use; do not redistribute this file.",
    }
    if found == "left":
        model["side"] = np.array([tochhand.SIDE_LEFT], dtype=np.int32)
    try:
        tochhand.validate(model)
    except tochhand.TochHandError as error:
        raise MANOImportError("the imported model breaks the .tochhand rules: %s" % error) from None
    return model


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("pickle", help="MANO_RIGHT.pkl or MANO_LEFT.pkl from the MANO website")
    parser.add_argument("--out", required=True, help="the .tochhand file to write")
    parser.add_argument("--side", choices=sorted(tochhand.SIDES),
                        help="the side the file must be (default: read from its geometry)")
    args = parser.parse_args(argv)
    try:
        model = convert(load_pickle(args.pickle), os.path.basename(args.pickle), args.side)
        tochhand.write(args.out, model)
    except (OSError, MANOImportError, tochhand.TochHandError) as error:
        print("import_mano: error: %s" % error, file=sys.stderr)
        return 1
    print("wrote %s: a %s hand, %d vertices, %d faces" % (
        args.out, tochhand.side(model), len(model["v_template"]), len(model["faces"])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
