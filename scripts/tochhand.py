"""The `.tochhand` v1 hand model container and a reference implementation of its posing.

The format and the posing equations are specified in docs/HAND_MODEL_FORMAT.md. A model is a dict
mapping record names to numpy arrays (float32 / int32) or, for text records, to `str`.

    model = read("data/hand/webxr_right.tochhand")
    vertices, keypoints = pose(model, pose48, betas10, trans3)
    write("copy.tochhand", model)
"""

import struct

import numpy as np

MAGIC = b"TOCHHAND"
VERSION = 1
NUM_JOINTS = 16
NUM_BETAS = 10
NUM_TIPS = 5
NUM_POSEDIRS = 9 * (NUM_JOINTS - 1)
NUM_ARTICULATION = 3 * (NUM_JOINTS - 1)
# The values of the `side` record; a file without it is a right hand.
SIDE_RIGHT = 0
SIDE_LEFT = 1
SIDES = {"right": SIDE_RIGHT, "left": SIDE_LEFT}

DTYPE_F32 = 1
DTYPE_I32 = 2
DTYPE_TEXT = 3
_ELEMENT_SIZE = {DTYPE_F32: 4, DTYPE_I32: 4, DTYPE_TEXT: 1}
_NUMPY_DTYPE = {DTYPE_F32: np.dtype("<f4"), DTYPE_I32: np.dtype("<i4")}
_DTYPE_NAME = {DTYPE_F32: "f32", DTYPE_I32: "i32", DTYPE_TEXT: "text"}

# name -> (dtype, shape, required). A shape entry is an int, "V" (vertices), "F" (faces), "K"
# (PCA components, 1 to 45) or None (any length, text only).
RECORDS = {
    "side": (DTYPE_I32, (1,), False),
    "v_template": (DTYPE_F32, ("V", 3), True),
    "faces": (DTYPE_I32, ("F", 3), True),
    "weights": (DTYPE_F32, ("V", NUM_JOINTS), True),
    "parents": (DTYPE_I32, (NUM_JOINTS,), True),
    "shapedirs": (DTYPE_F32, ("V", 3, NUM_BETAS), True),
    "joint_regressor": (DTYPE_F32, (NUM_JOINTS, "V"), True),
    "tip_regressor": (DTYPE_F32, (NUM_TIPS, "V"), True),
    "posedirs": (DTYPE_F32, ("V", 3, NUM_POSEDIRS), False),
    "hands_mean": (DTYPE_F32, (NUM_ARTICULATION,), False),
    "hands_components": (DTYPE_F32, ("K", NUM_ARTICULATION), False),
    "source": (DTYPE_TEXT, (None,), False),
    "license": (DTYPE_TEXT, (None,), False),
}

# Tolerances of the value rules (float32 data).
WEIGHT_SUM_TOL = 1e-4
REGRESSOR_SUM_TOL = 1e-3


class TochHandError(ValueError):
    """A `.tochhand` file or model that breaks the format."""


def edge_problems(faces, num_vertices):
    """Why `faces` is not a closed, consistently oriented triangle surface, or None if it is.

    Closed: every undirected edge is in exactly two triangles. Consistently oriented: those two
    triangles use the edge in opposite directions.
    """
    faces = np.asarray(faces, dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        return "faces must be a non-empty [F, 3] array"
    if faces.min() < 0 or faces.max() >= num_vertices:
        return "a face index is outside [0, %d)" % num_vertices
    if np.any((faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2])
              | (faces[:, 2] == faces[:, 0])):
        return "a triangle repeats a vertex"
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = directed[:, 0] * num_vertices + directed[:, 1]
    unique_directed, counts = np.unique(key, return_counts=True)
    if np.any(counts > 1):
        a, b = divmod(int(unique_directed[np.argmax(counts > 1)]), num_vertices)
        return "edge %d->%d is used twice in the same direction (orientation flip or " \
               "non-manifold edge)" % (a, b)
    reverse = directed[:, 1] * num_vertices + directed[:, 0]
    missing = ~np.isin(reverse, unique_directed)
    if np.any(missing):
        a, b = directed[np.argmax(missing)]
        return "edge %d-%d is in only one triangle (the surface has a hole)" % (a, b)
    return None


def signed_volume(vertices, faces):
    """Volume enclosed by a closed surface; positive when its triangles wind counter-clockwise
    seen from outside."""
    v = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)


def face_normals(vertices, faces):
    """Unnormalised normals (twice the area) of the triangles."""
    v = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    return np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])


def _dims(model):
    """(V, F) from the required records, before their shapes are checked in full."""
    for name in ("v_template", "faces"):
        if name not in model:
            raise TochHandError("missing required record '%s'" % name)
    v_template = np.asarray(model["v_template"])
    faces = np.asarray(model["faces"])
    if v_template.ndim != 2 or faces.ndim != 2:
        raise TochHandError("'v_template' and 'faces' must be 2-D arrays")
    return v_template.shape[0], faces.shape[0]


def validate(model):
    """Raises TochHandError if `model` breaks a rule of docs/HAND_MODEL_FORMAT.md."""
    for name, (_, _, required) in RECORDS.items():
        if required and name not in model:
            raise TochHandError("missing required record '%s'" % name)
    num_vertices, num_faces = _dims(model)
    if num_vertices < 4 or num_faces < 4:
        raise TochHandError("the mesh needs at least 4 vertices and 4 faces, got V=%d F=%d"
                            % (num_vertices, num_faces))
    sizes = {"V": num_vertices, "F": num_faces}
    if "hands_components" in model:
        num_components = np.asarray(model["hands_components"]).shape[0]
        if not 1 <= num_components <= NUM_ARTICULATION:
            raise TochHandError("record 'hands_components' has %d rows, expected 1 to %d"
                                % (num_components, NUM_ARTICULATION))
        sizes["K"] = num_components
    for name, value in model.items():
        if name not in RECORDS:
            continue
        dtype, shape, _ = RECORDS[name]
        if dtype == DTYPE_TEXT:
            if not isinstance(value, str):
                raise TochHandError("record '%s' must be text, got %s"
                                    % (name, type(value).__name__))
            continue
        array = np.asarray(value)
        kind_ok = (array.dtype.kind == "f") if dtype == DTYPE_F32 else (array.dtype.kind in "iu")
        if not kind_ok:
            raise TochHandError("record '%s' must be %s, got numpy dtype %s"
                                % (name, _DTYPE_NAME[dtype], array.dtype))
        expected = tuple(sizes.get(d, d) for d in shape)
        if array.shape != expected:
            raise TochHandError("record '%s' has shape %s, expected %s"
                                % (name, list(array.shape), list(expected)))
        if dtype == DTYPE_F32 and not np.all(np.isfinite(array)):
            raise TochHandError("record '%s' has a non-finite value" % name)
        if dtype == DTYPE_I32 and (array.min() < -2**31 or array.max() >= 2**31):
            raise TochHandError("record '%s' has a value outside int32" % name)

    if "side" in model and int(np.asarray(model["side"])[0]) not in (SIDE_RIGHT, SIDE_LEFT):
        raise TochHandError("record 'side' is %d, expected %d (right) or %d (left)"
                            % (int(np.asarray(model["side"])[0]), SIDE_RIGHT, SIDE_LEFT))

    parents = np.asarray(model["parents"], dtype=np.int64)
    if parents[0] != -1:
        raise TochHandError("parents[0] must be -1 (the wrist is the root), got %d" % parents[0])
    for k in range(1, NUM_JOINTS):
        if not 0 <= parents[k] < k:
            raise TochHandError("parents[%d] = %d: a parent must be a joint that precedes its "
                                "child" % (k, parents[k]))

    problem = edge_problems(model["faces"], num_vertices)
    if problem:
        raise TochHandError("faces: %s" % problem)
    volume = signed_volume(model["v_template"], model["faces"])
    if volume <= 0:
        raise TochHandError("faces wind clockwise seen from outside (signed volume %.3g m^3 "
                            "is not positive)" % volume)

    weights = np.asarray(model["weights"], dtype=np.float64)
    if weights.min() < -WEIGHT_SUM_TOL:
        row = int(np.argmin(weights.min(axis=1)))
        raise TochHandError("weights row %d has a negative weight %.6g" % (row, weights[row].min()))
    row_error = np.abs(weights.sum(axis=1) - 1.0)
    if row_error.max() > WEIGHT_SUM_TOL:
        row = int(np.argmax(row_error))
        raise TochHandError("weights row %d sums to %.6g, not 1" % (row, weights[row].sum()))
    for name in ("joint_regressor", "tip_regressor"):
        sums = np.asarray(model[name], dtype=np.float64).sum(axis=1)
        row_error = np.abs(sums - 1.0)
        if row_error.max() > REGRESSOR_SUM_TOL:
            row = int(np.argmax(row_error))
            raise TochHandError("%s row %d sums to %.6g, not 1" % (name, row, sums[row]))


def _encode(name, value):
    dtype = RECORDS[name][0] if name in RECORDS else None
    if isinstance(value, str):
        if dtype not in (None, DTYPE_TEXT):
            raise TochHandError("record '%s' must be an array, got text" % name)
        data = value.encode("utf-8")
        return DTYPE_TEXT, (len(data),), data
    array = np.asarray(value)
    if dtype is None:
        dtype = DTYPE_F32 if array.dtype.kind == "f" else DTYPE_I32
    if array.ndim < 1 or array.ndim > 4:
        raise TochHandError("record '%s' must have 1 to 4 dimensions, got %d" % (name, array.ndim))
    data = np.ascontiguousarray(array, dtype=_NUMPY_DTYPE[dtype]).tobytes()
    return dtype, array.shape, data


def dumps(model):
    """The bytes of a `.tochhand` file holding `model` (validated first)."""
    validate(model)
    records = [name for name in RECORDS if name in model]
    records += [name for name in model if name not in RECORDS]
    out = [MAGIC, struct.pack("<II", VERSION, len(records))]
    for name in records:
        raw_name = name.encode("ascii")
        if not raw_name:
            raise TochHandError("a record name must not be empty")
        dtype, shape, data = _encode(name, model[name])
        out.append(struct.pack("<I", len(raw_name)))
        out.append(raw_name)
        out.append(struct.pack("<BBH", dtype, len(shape), 0))
        out.append(struct.pack("<%dI" % len(shape), *shape))
        out.append(data)
    return b"".join(out)


def loads(data):
    """Parses and validates the bytes of a `.tochhand` file. Unknown records are skipped."""
    view = memoryview(data)
    offset = 0

    def take(count, what):
        nonlocal offset
        if offset + count > len(view):
            raise TochHandError("truncated file: %s needs %d bytes at offset %d, file has %d"
                                % (what, count, offset, len(view)))
        chunk = view[offset:offset + count]
        offset += count
        return chunk

    if bytes(take(8, "magic")) != MAGIC:
        raise TochHandError("not a .tochhand file (wrong magic)")
    version, num_records = struct.unpack("<II", take(8, "header"))
    if version != VERSION:
        raise TochHandError("unsupported .tochhand version %d (this reader knows %d)"
                            % (version, VERSION))
    model = {}
    seen = set()
    for index in range(num_records):
        (name_length,) = struct.unpack("<I", take(4, "record %d name length" % index))
        try:
            name = bytes(take(name_length, "record %d name" % index)).decode("ascii")
        except UnicodeDecodeError as error:
            raise TochHandError("record %d has a non-ASCII name" % index) from error
        if not name:
            raise TochHandError("record %d has an empty name" % index)
        if name in seen:
            raise TochHandError("record '%s' appears twice" % name)
        seen.add(name)
        dtype, ndim, reserved = struct.unpack("<BBH", take(4, "record '%s' header" % name))
        if dtype not in _ELEMENT_SIZE:
            raise TochHandError("record '%s' has unknown dtype %d" % (name, dtype))
        if not 1 <= ndim <= 4:
            raise TochHandError("record '%s' has %d dimensions, must be 1 to 4" % (name, ndim))
        if reserved != 0:
            raise TochHandError("record '%s' has a non-zero reserved field" % name)
        shape = struct.unpack("<%dI" % ndim, take(4 * ndim, "record '%s' shape" % name))
        count = int(np.prod(shape, dtype=np.int64))
        payload = take(count * _ELEMENT_SIZE[dtype], "record '%s' data" % name)
        if name not in RECORDS:
            continue
        if dtype != RECORDS[name][0]:
            raise TochHandError("record '%s' has dtype %s, expected %s"
                                % (name, _DTYPE_NAME[dtype], _DTYPE_NAME[RECORDS[name][0]]))
        if dtype == DTYPE_TEXT:
            if ndim != 1:
                raise TochHandError("text record '%s' must have 1 dimension" % name)
            try:
                model[name] = bytes(payload).decode("utf-8")
            except UnicodeDecodeError as error:
                raise TochHandError("record '%s' is not valid UTF-8" % name) from error
        else:
            model[name] = np.frombuffer(payload, dtype=_NUMPY_DTYPE[dtype]).reshape(shape).copy()
    if offset != len(view):
        raise TochHandError("%d trailing bytes after the last record" % (len(view) - offset))
    validate(model)
    return model


def read(path):
    """Reads and validates a `.tochhand` file."""
    with open(path, "rb") as stream:
        data = stream.read()
    try:
        return loads(data)
    except TochHandError as error:
        raise TochHandError("%s: %s" % (path, error)) from None


def write(path, model):
    """Validates `model` and writes it as a `.tochhand` file."""
    data = dumps(model)
    with open(path, "wb") as stream:
        stream.write(data)


def rodrigues(axis_angle):
    """Rotation matrices [N, 3, 3] from axis-angle vectors [N, 3]."""
    axis_angle = np.asarray(axis_angle, dtype=np.float64).reshape(-1, 3)
    angle = np.linalg.norm(axis_angle, axis=1)
    safe = np.where(angle > 1e-12, angle, 1.0)
    k = axis_angle / safe[:, None]
    cross = np.zeros((len(k), 3, 3))
    cross[:, 0, 1], cross[:, 0, 2] = -k[:, 2], k[:, 1]
    cross[:, 1, 0], cross[:, 1, 2] = k[:, 2], -k[:, 0]
    cross[:, 2, 0], cross[:, 2, 1] = -k[:, 1], k[:, 0]
    s = np.where(angle > 1e-12, np.sin(angle), 0.0)[:, None, None]
    c = np.where(angle > 1e-12, 1.0 - np.cos(angle), 0.0)[:, None, None]
    return np.eye(3)[None] + s * cross + c * (cross @ cross)


def side(model):
    """"right" or "left": the side the model's arrays describe."""
    value = int(np.asarray(model["side"])[0]) if "side" in model else SIDE_RIGHT
    return "left" if value == SIDE_LEFT else "right"


def pose(model, pose48, betas10, trans3):
    """Poses `model` by the equations of docs/HAND_MODEL_FORMAT.md (float64), applied to its
    arrays as they stand: a hand of the model's own side (`side(model)`), with that side's
    parameters.

    Returns (vertices [V, 3], keypoints [21, 3]): the keypoints are the 16 joints in MANO order,
    then the tips of the thumb, index, middle, ring and pinky.
    """
    theta = np.asarray(pose48, dtype=np.float64).reshape(NUM_JOINTS, 3)
    betas = np.asarray(betas10, dtype=np.float64).reshape(NUM_BETAS)
    trans = np.asarray(trans3, dtype=np.float64).reshape(3)
    parents = np.asarray(model["parents"])

    v_shaped = np.asarray(model["v_template"], np.float64) \
        + np.asarray(model["shapedirs"], np.float64) @ betas
    joints = np.asarray(model["joint_regressor"], np.float64) @ v_shaped
    rotations = rodrigues(theta)
    if "posedirs" in model:
        pose_feature = (rotations[1:] - np.eye(3)[None]).reshape(-1)
        v_shaped = v_shaped + np.asarray(model["posedirs"], np.float64) @ pose_feature

    world = np.zeros((NUM_JOINTS, 4, 4))
    for k in range(NUM_JOINTS):
        local = np.eye(4)
        local[:3, :3] = rotations[k]
        local[:3, 3] = joints[k] if k == 0 else joints[k] - joints[parents[k]]
        world[k] = local if k == 0 else world[parents[k]] @ local

    skinning = world.copy()
    skinning[:, :3, 3] -= np.einsum("kij,kj->ki", world[:, :3, :3], joints)
    blended = np.einsum("vk,kij->vij", np.asarray(model["weights"], np.float64), skinning)
    v_posed = np.einsum("vij,vj->vi", blended[:, :3, :3], v_shaped) + blended[:, :3, 3]

    tips = np.asarray(model["tip_regressor"], np.float64) @ v_posed
    keypoints = np.concatenate([world[:, :3, 3], tips]) + trans
    return v_posed + trans, keypoints
