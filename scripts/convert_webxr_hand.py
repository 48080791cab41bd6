#!/usr/bin/python3
"""Builds toch-stream's embedded default hand from the WebXR generic hand (MIT licence).

Input: dist/profiles/generic-hand/right.glb of the npm package @webxr-input-profiles/assets@1.0.20.

    convert_webxr_hand.py --glb right.glb --out data/hand/webxr_right.tochhand
    convert_webxr_hand.py --glb right.glb --check data/hand/webxr_right.tochhand

The conversion (docs/HAND_MODEL.md): parse the glTF binary, weld the UV seams, merge the 25 WebXR
joints into MANO's 16, straighten the fingers by skinning, orient the hand like MANO's flat hand
(wrist at the origin, fingers along -x, palm towards -y, thumb on +z), then build ten smooth linear
shape components and affine joint and tip regressors. The result is deterministic.
"""

import argparse
import json
import os
import struct
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tochhand  # noqa: E402

PACKAGE = "@webxr-input-profiles/assets"
PACKAGE_VERSION = "1.0.20"
PACKAGE_FILE = "dist/profiles/generic-hand/right.glb"

MIT_LICENSE = """MIT License

Copyright (c) 2019 Amazon

Permission is hereby granted, free of charge, to any person obtaining a copy
of this software and associated documentation files (the "Software"), to deal
in the Software without restriction, including without limitation the rights
to use, copy, modify, merge, publish, distribute, sublicense, and/or sell
copies of the Software, and to permit persons to whom the Software is furnished
to do so, subject to the following conditions:

The above copyright notice and this permission notice (including the next
paragraph) shall be included in all copies or substantial portions of the
Software.

THE SOFTWARE IS PROVIDED "AS IS", WITHOUT WARRANTY OF ANY KIND, EXPRESS OR
IMPLIED, INCLUDING BUT NOT LIMITED TO THE WARRANTIES OF MERCHANTABILITY, FITNESS
FOR A PARTICULAR PURPOSE AND NONINFRINGEMENT. IN NO EVENT SHALL THE AUTHORS
OR COPYRIGHT HOLDERS BE LIABLE FOR ANY CLAIM, DAMAGES OR OTHER LIABILITY,
WHETHER IN AN ACTION OF CONTRACT, TORT OR OTHERWISE, ARISING FROM, OUT OF
OR IN CONNECTION WITH THE SOFTWARE OR THE USE OR OTHER DEALINGS IN THE SOFTWARE.
"""

SOURCE = (
    "npm package %s@%s, file %s (the WebXR generic right hand). Converted by "
    "scripts/convert_webxr_hand.py: UV seams welded, the 25 WebXR joints merged into MANO's 16, "
    "fingers and thumb straightened by skinning, re-oriented to MANO's flat-hand axes (wrist at "
    "the origin, fingers -x, palm -y, thumb +z), with 10 synthetic linear shape components and "
    "affine joint and tip regressors; no pose correctives."
    % (PACKAGE, PACKAGE_VERSION, PACKAGE_FILE))

FINGERS = ("index", "middle", "ring", "pinky")
# MANO joint index of each WebXR joint (tips and non-thumb metacarpals handled separately).
MANO_BASE = {"index": 1, "middle": 4, "pinky": 7, "ring": 10, "thumb": 13}
PHALANGES = ("phalanx-proximal", "phalanx-intermediate", "phalanx-distal")
THUMB_JOINTS = ("thumb-metacarpal", "thumb-phalanx-proximal", "thumb-phalanx-distal")
TIP_ORDER = ("thumb", "index", "middle", "ring", "pinky")

WELD_TOLERANCE = 1e-6
CHECK_TOLERANCE = 1e-6
REGRESSOR_NEIGHBOURS = 24
TIP_NEIGHBOURS = 16
TIP_DISTAL_WEIGHT = 0.999

# Shape components: (fraction per unit beta) -- about one standard deviation of adult hands.
SIZE_STEP = 0.06
PALM_WIDTH_STEP = 0.05
PALM_LENGTH_STEP = 0.05
THICKNESS_STEP = 0.08
LENGTH_STEP = 0.06
GIRTH_STEP = 0.08
GIRTH_SMOOTHING = 20


class ConversionError(RuntimeError):
    """The input is not the expected WebXR hand, or a check of the result failed."""


def webxr_joint_names():
    names = ["wrist"]
    names += ["thumb-metacarpal", "thumb-phalanx-proximal", "thumb-phalanx-distal", "thumb-tip"]
    for finger in FINGERS:
        prefix = finger + "-finger-"
        names += [prefix + "metacarpal"] + [prefix + p for p in PHALANGES] + [prefix + "tip"]
    return names


def mano_joint(name):
    """MANO joint of a skinned WebXR joint, or None for a tip."""
    if name == "wrist" or name.endswith("-metacarpal") and not name.startswith("thumb"):
        return 0
    if name.startswith("thumb-"):
        return MANO_BASE["thumb"] + THUMB_JOINTS.index(name) if name in THUMB_JOINTS else None
    finger, part = name.split("-finger-")
    return MANO_BASE[finger] + PHALANGES.index(part) if part in PHALANGES else None


def mano_joint_webxr_names():
    """The WebXR joint at each MANO joint's position, and at each tip."""
    joints = ["wrist"] * tochhand.NUM_JOINTS
    for finger in FINGERS:
        for i, part in enumerate(PHALANGES):
            joints[MANO_BASE[finger] + i] = finger + "-finger-" + part
    for i, name in enumerate(THUMB_JOINTS):
        joints[MANO_BASE["thumb"] + i] = name
    tips = ["thumb-tip"] + [f + "-finger-tip" for f in TIP_ORDER[1:]]
    return joints, tips


def mano_parents():
    parents = [-1] * tochhand.NUM_JOINTS
    for base in MANO_BASE.values():
        parents[base], parents[base + 1], parents[base + 2] = 0, base, base + 1
    return np.array(parents, dtype=np.int32)


# glTF binary parsing -------------------------------------------------------------------------

_COMPONENT = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def parse_glb(data):
    """(gltf JSON dict, BIN chunk bytes) of a binary glTF 2.0 file."""
    if len(data) < 20 or data[:4] != b"glTF":
        raise ConversionError("not a binary glTF file (no 'glTF' magic)")
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise ConversionError("glTF version %d, expected 2" % version)
    if length > len(data):
        raise ConversionError("truncated glTF: header says %d bytes, file has %d"
                              % (length, len(data)))
    gltf, binary, offset = None, None, 12
    while offset + 8 <= length:
        chunk_length, chunk_type = struct.unpack_from("<II", data, offset)
        chunk = data[offset + 8:offset + 8 + chunk_length]
        if len(chunk) != chunk_length:
            raise ConversionError("truncated glTF chunk at offset %d" % offset)
        if chunk_type == 0x4E4F534A:
            gltf = json.loads(chunk.decode("utf-8"))
        elif chunk_type == 0x004E4942 and binary is None:
            binary = chunk
        offset += 8 + chunk_length + (-chunk_length % 4)
    if gltf is None or binary is None:
        raise ConversionError("the glTF file lacks its JSON or BIN chunk")
    return gltf, binary


def read_accessor(gltf, binary, index):
    accessor = gltf["accessors"][index]
    view = gltf["bufferViews"][accessor["bufferView"]]
    if view.get("buffer", 0) != 0:
        raise ConversionError("accessor %d is not in the GLB's own buffer" % index)
    dtype = np.dtype(_COMPONENT[accessor["componentType"]])
    width = _COMPONENTS[accessor["type"]]
    count = accessor["count"]
    start = view.get("byteOffset", 0) + accessor.get("byteOffset", 0)
    stride = view.get("byteStride", dtype.itemsize * width)
    rows = [np.frombuffer(binary, dtype, width, start + i * stride) for i in range(count)] \
        if stride != dtype.itemsize * width else \
        [np.frombuffer(binary, dtype, width * count, start)]
    values = np.concatenate(rows).reshape(count, width)
    if accessor.get("normalized"):
        values = values.astype(np.float64) / np.iinfo(dtype).max
    return values


def quaternion_matrix(q):
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def node_matrix(node):
    if "matrix" in node:
        return np.array(node["matrix"], dtype=np.float64).reshape(4, 4).T
    matrix = np.eye(4)
    matrix[:3, :3] = quaternion_matrix(node.get("rotation", [0, 0, 0, 1])) \
        * np.asarray(node.get("scale", [1, 1, 1]), dtype=np.float64)
    matrix[:3, 3] = node.get("translation", [0, 0, 0])
    return matrix


def world_matrices(gltf):
    nodes = gltf["nodes"]
    parent = {}
    for i, node in enumerate(nodes):
        for child in node.get("children", []):
            parent[child] = i
    world = {}

    def resolve(i):
        if i not in world:
            local = node_matrix(nodes[i])
            world[i] = resolve(parent[i]) @ local if i in parent else local
        return world[i]

    for i in range(len(nodes)):
        resolve(i)
    return world, parent


def load_webxr_hand(path):
    """Rest mesh, 25-joint skinning and joint positions of the WebXR hand, in the model frame."""
    with open(path, "rb") as stream:
        gltf, binary = parse_glb(stream.read())
    nodes = gltf["nodes"]
    world, parent = world_matrices(gltf)
    skinned = [i for i, n in enumerate(nodes) if "mesh" in n and "skin" in n]
    if len(skinned) != 1:
        raise ConversionError("expected one skinned mesh node, found %d" % len(skinned))
    mesh_node = nodes[skinned[0]]
    primitives = gltf["meshes"][mesh_node["mesh"]]["primitives"]
    if len(primitives) != 1 or primitives[0].get("mode", 4) != 4:
        raise ConversionError("expected one triangle primitive in the hand mesh")
    attributes = primitives[0]["attributes"]
    for key in ("POSITION", "JOINTS_0", "WEIGHTS_0"):
        if key not in attributes:
            raise ConversionError("the hand mesh lacks %s" % key)
    if "JOINTS_1" in attributes or "WEIGHTS_1" in attributes:
        raise ConversionError("more than 4 skinning influences are not supported")
    positions = read_accessor(gltf, binary, attributes["POSITION"]).astype(np.float64)
    joint_ids = read_accessor(gltf, binary, attributes["JOINTS_0"]).astype(np.int64)
    influences = read_accessor(gltf, binary, attributes["WEIGHTS_0"]).astype(np.float64)
    faces = read_accessor(gltf, binary, primitives[0]["indices"]).astype(np.int64).reshape(-1, 3)

    skin = gltf["skins"][mesh_node["skin"]]
    skin_nodes = skin["joints"]
    inverse_bind = read_accessor(gltf, binary, skin["inverseBindMatrices"]).astype(np.float64)
    inverse_bind = inverse_bind.reshape(-1, 4, 4).transpose(0, 2, 1)
    names = [nodes[i].get("name", "") for i in skin_nodes]
    expected = webxr_joint_names()
    if sorted(names) != sorted(expected):
        raise ConversionError("the skin's joints are not the 25 WebXR hand joints: missing %s, "
                              "unexpected %s" % (sorted(set(expected) - set(names)),
                                                 sorted(set(names) - set(expected))))
    armature = {parent.get(i) for i in skin_nodes}
    if len(armature) != 1:
        raise ConversionError("the hand joints are not all children of one node (Armature)")

    # glTF skinning at rest: v = sum_k w_k (world_k * inverse_bind_k) v_bind. The mesh node's own
    # transform does not apply to a skinned mesh.
    bind = np.stack([world[i] @ inverse_bind[k] for k, i in enumerate(skin_nodes)])
    per_vertex = np.einsum("vi,vikl->vkl", influences, bind[joint_ids])
    positions = np.einsum("vkl,vl->vk", per_vertex[:, :3, :3], positions) + per_vertex[:, :3, 3]

    weights25 = np.zeros((len(positions), len(skin_nodes)))
    np.add.at(weights25, (np.repeat(np.arange(len(positions)), 4), joint_ids.reshape(-1)),
              influences.reshape(-1))
    joint_position = {names[k]: world[i][:3, 3].copy() for k, i in enumerate(skin_nodes)}
    return positions, faces, weights25, names, joint_position


def weld(positions, faces, weights):
    """Merges vertices at the same position (UV seams); keeps first-occurrence order."""
    key = np.round(positions / WELD_TOLERANCE).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    remap = rank[inverse]
    keep = first[order]
    if np.abs(weights - weights[keep][remap]).max() > 1e-5:
        raise ConversionError("vertices welded at a UV seam have different skinning weights")
    return positions[keep], remap[faces], weights[keep]


def check_surface(vertices, faces, what):
    problem = tochhand.edge_problems(faces, len(vertices))
    if problem:
        raise ConversionError("%s is not a closed, consistently oriented surface: %s"
                              % (what, problem))
    volume = tochhand.signed_volume(vertices, faces)
    if volume <= 0:
        raise ConversionError("%s has inward normals (signed volume %.3g)" % (what, volume))


# Geometry -----------------------------------------------------------------------------------

def rotation_between(a, b):
    """The smallest rotation taking direction a to direction b."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    sin, cos = np.linalg.norm(axis), float(np.dot(a, b))
    if sin < 1e-12:
        if cos > 0:
            return np.eye(3)
        raise ConversionError("cannot straighten a bone that points backwards")
    k = axis / sin
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + sin * cross + (1 - cos) * cross @ cross


def skin(vertices, weights, rotations, old_joints, new_joints):
    """Linear blend skinning with per-joint world rotations about the old joint positions."""
    transformed = np.einsum("kij,vj->vki", rotations, vertices) \
        + (new_joints - np.einsum("kij,kj->ki", rotations, old_joints))[None]
    return np.einsum("vk,vki->vi", weights, transformed)


def palm_normal(joints, tips, axis):
    """Unit normal of the plane through the wrist and the four knuckles that best fits them while
    containing `axis` (the wrist to middle-knuckle direction). It points out of the palm: the
    relaxed fingers curl towards that side."""
    points = joints[[0] + [MANO_BASE[f] for f in FINGERS]]
    basis = np.linalg.svd(np.eye(3) - np.outer(axis, axis))[0][:, :2]
    planar = (points - points.mean(axis=0)) @ basis
    normal = basis @ np.linalg.svd(planar)[2][1]
    curl = sum(np.dot(tips[TIP_ORDER.index(f)] - joints[MANO_BASE[f]], normal) for f in FINGERS)
    return normal if curl > 0 else -normal


def straighten(vertices, weights, joints, tips):
    """Re-poses the hand with straight fingers and thumb, fingers parallel to the palm plane.

    Returns the new vertices, joints, tips and the palm normal. The wrist and palm (joint 0) and
    the thumb's base (joint 13) keep their pose.
    """
    axis = joints[MANO_BASE["middle"]] - joints[0]
    axis /= np.linalg.norm(axis)
    normal = palm_normal(joints, tips, axis)
    rotations = np.tile(np.eye(3), (tochhand.NUM_JOINTS, 1, 1))
    new_joints = joints.copy()
    new_tips = tips.copy()
    for tip_index, finger in enumerate(TIP_ORDER):
        base = MANO_BASE[finger]
        chain = [base, base + 1, base + 2]
        ends = [joints[base + 1], joints[base + 2], tips[tip_index]]
        if finger == "thumb":
            target = joints[base + 1] - joints[base]
        else:
            target = tips[tip_index] - joints[base]
            target -= np.dot(target, normal) * normal
        for k, end in zip(chain, ends):
            if not (finger == "thumb" and k == base):
                rotations[k] = rotation_between(end - joints[k], target)
        for i, k in enumerate(chain):
            moved = new_joints[k] + rotations[k] @ (ends[i] - joints[k])
            if i < 2:
                new_joints[chain[i + 1]] = moved
            else:
                new_tips[tip_index] = moved
    return skin(vertices, weights, rotations, joints, new_joints), new_joints, new_tips, normal


def orientation(joints, normal):
    """Rotation to MANO's flat-hand axes: fingers -x, palm -y."""
    finger_axis = joints[MANO_BASE["middle"]] - joints[0]
    x_axis = -finger_axis / np.linalg.norm(finger_axis)
    y_axis = -(normal - np.dot(normal, x_axis) * x_axis)
    y_axis /= np.linalg.norm(y_axis)
    return np.stack([x_axis, y_axis, np.cross(x_axis, y_axis)])


# Shape space --------------------------------------------------------------------------------

def finger_joints(finger):
    base = MANO_BASE[finger]
    return [base, base + 1, base + 2]


def smooth(values, faces):
    """Values averaged with their neighbours over the mesh, GIRTH_SMOOTHING times."""
    num_vertices = len(values)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    adjacency = np.zeros((num_vertices, num_vertices))
    adjacency[edges[:, 0], edges[:, 1]] = 1
    adjacency[edges[:, 1], edges[:, 0]] = 1
    adjacency += np.eye(num_vertices)
    adjacency /= adjacency.sum(axis=1, keepdims=True)
    for _ in range(GIRTH_SMOOTHING):
        values = adjacency @ values
    return values


def shape_components(vertices, faces, weights, joints, tips):
    """shapedirs [V, 3, 10]: each component blends one affine offset map per joint with the
    skinning weights, so the field is smooth and exactly linear in beta."""
    num_joints = tochhand.NUM_JOINTS
    linear = np.zeros((tochhand.NUM_BETAS, num_joints, 3, 3))
    offset = np.zeros((tochhand.NUM_BETAS, num_joints, 3))
    identity = np.eye(3)
    e = identity  # the model axes, e[0] = x
    knuckle_z = np.mean([joints[MANO_BASE[f]][2] for f in FINGERS])

    # 0: overall size about the wrist (the origin).
    linear[0] = SIZE_STEP * identity
    # 1: hand width along z about the knuckles' mean z, the palm and the four fingers alike (one
    # map, so the webs between the fingers stretch evenly); the thumb is carried along.
    linear[1] = PALM_WIDTH_STEP * np.outer(e[2], e[2])
    offset[1] = -PALM_WIDTH_STEP * knuckle_z * e[2]
    # 2: palm length along x from the wrist; fingers and thumb carried along.
    linear[2, 0] = PALM_LENGTH_STEP * np.outer(e[0], e[0])
    for finger in TIP_ORDER:
        offset[2, finger_joints(finger)] = PALM_LENGTH_STEP * joints[MANO_BASE[finger]][0] * e[0]
    thumb = finger_joints("thumb")
    linear[1, thumb] = 0
    offset[1, thumb] = PALM_WIDTH_STEP * (joints[MANO_BASE["thumb"]][2] - knuckle_z) * e[2]
    # 3: thickness along y about the palm plane (y = 0).
    linear[3] = THICKNESS_STEP * np.outer(e[1], e[1])
    # 4-8: length of each digit along its axis from its base.
    girth = np.zeros((len(vertices), 3))
    for c, finger in enumerate(TIP_ORDER):
        base = joints[MANO_BASE[finger]]
        direction = tips[c] - base
        direction /= np.linalg.norm(direction)
        along = np.outer(direction, direction)
        for k in finger_joints(finger):
            linear[4 + c, k] = LENGTH_STEP * along
            offset[4 + c, k] = -LENGTH_STEP * along @ base
        # 9: girth, radial about the digit's axis. It fades with the square of the digit's share
        # of the skinning, smoothed over the surface, so the webs between digits, skinned to two
        # of them, do not fold.
        membership = smooth(weights[:, finger_joints(finger)].sum(axis=1), faces)
        girth += (membership ** 2)[:, None] * GIRTH_STEP * (vertices - base) @ (identity - along)

    per_joint = np.einsum("ckij,vj->vkic", linear, vertices) + offset.transpose(1, 2, 0)[None]
    shapedirs = np.einsum("vk,vkic->vic", weights, per_joint)
    shapedirs[:, :, 9] = girth
    return shapedirs


def affine_regressor(vertices, target, candidates, count):
    """Minimum-norm weights over the `count` nearest candidates with sum 1 and
    weights . v = target."""
    candidates = np.asarray(candidates)
    distance = np.linalg.norm(vertices[candidates] - target, axis=1)
    nearest = candidates[np.lexsort((candidates, distance))[:count]]
    system = np.vstack([vertices[nearest].T, np.ones(len(nearest))])
    rhs = np.append(target, 1.0)
    solution = system.T @ np.linalg.solve(system @ system.T, rhs)
    row = np.zeros(len(vertices))
    row[nearest] = solution
    return row


def regressors(vertices, weights, joints, tips):
    num_vertices = len(vertices)
    joint_rows = [affine_regressor(vertices, joints[k], np.arange(num_vertices),
                                   REGRESSOR_NEIGHBOURS) for k in range(tochhand.NUM_JOINTS)]
    tip_rows = []
    for c, finger in enumerate(TIP_ORDER):
        distal = MANO_BASE[finger] + 2
        candidates = np.flatnonzero(weights[:, distal] >= TIP_DISTAL_WEIGHT)
        if len(candidates) < TIP_NEIGHBOURS:
            raise ConversionError("only %d vertices are skinned to the %s's distal joint"
                                  % (len(candidates), finger))
        tip_rows.append(affine_regressor(vertices, tips[c], candidates, TIP_NEIGHBOURS))
    return np.array(joint_rows), np.array(tip_rows)


# Checks -------------------------------------------------------------------------------------

def shape_samples():
    """Betas the shape space must keep unfolded: each component and each pair of components at
    +-3, and uniform samples of [-3, 3]^10. (Corners of the whole box that combine a much smaller
    hand with much thicker fingers make neighbouring fingers collide and are not required.)"""
    n = tochhand.NUM_BETAS
    samples = [np.eye(n)[i] * s for i in range(n) for s in (-3.0, 3.0)]
    for i in range(n):
        for j in range(i + 1, n):
            for si in (-3.0, 3.0):
                for sj in (-3.0, 3.0):
                    betas = np.zeros(n)
                    betas[i], betas[j] = si, sj
                    samples.append(betas)
    samples = np.array(samples)
    return np.concatenate([samples, np.random.default_rng(0).uniform(-3, 3, (2000, n))])


def check_shape_space(model):
    """No face flips its normal for the betas of shape_samples(); returns the smallest cosine
    between a face's shaped and rest normals."""
    vertices = np.asarray(model["v_template"], np.float64)
    shapedirs = np.asarray(model["shapedirs"], np.float64)
    faces = model["faces"]
    rest = tochhand.face_normals(vertices, faces)
    rest /= np.linalg.norm(rest, axis=1, keepdims=True)
    worst = np.inf
    for betas in shape_samples():
        normals = tochhand.face_normals(vertices + shapedirs @ betas, faces)
        cosine = np.einsum("ij,ij->i", normals, rest) / np.linalg.norm(normals, axis=1)
        if cosine.min() <= 0:
            raise ConversionError("betas %s flip face %d" % (betas, int(np.argmin(cosine))))
        worst = min(worst, float(cosine.min()))
    return worst


def build(glb_path):
    """The embedded hand model (a dict for tochhand.write) from the WebXR right.glb."""
    positions, faces, weights25, names, joint_position = load_webxr_hand(glb_path)
    merged = np.zeros((len(positions), tochhand.NUM_JOINTS))
    for k, name in enumerate(names):
        target = mano_joint(name)
        if target is None:
            if weights25[:, k].max() > 1e-6:
                raise ConversionError("the tip joint %s carries skinning weight" % name)
        else:
            merged[:, target] += weights25[:, k]
    if np.abs(merged.sum(axis=1) - 1).max() > 1e-5:
        raise ConversionError("the glb's skinning weights do not sum to 1")
    merged /= merged.sum(axis=1, keepdims=True)

    vertices, faces, weights = weld(positions, faces, merged)
    check_surface(vertices, faces, "the welded WebXR mesh")

    joint_names, tip_names = mano_joint_webxr_names()
    joints = np.array([joint_position[n] for n in joint_names])
    tips = np.array([joint_position[n] for n in tip_names])

    straight, joints, tips, normal = straighten(vertices, weights, joints, tips)
    flips = np.einsum("ij,ij->i", tochhand.face_normals(straight, faces),
                      tochhand.face_normals(vertices, faces)) <= 0
    if np.any(flips):
        raise ConversionError("straightening the fingers flips %d faces" % int(flips.sum()))

    rotation = orientation(joints, normal)
    origin = joints[0].copy()
    vertices = (straight - origin) @ rotation.T
    joints = (joints - origin) @ rotation.T
    tips = (tips - origin) @ rotation.T
    if tips[0, 2] <= 0:
        raise ConversionError("the thumb is not on the +z side; is this a right hand?")
    check_surface(vertices, faces, "the re-posed mesh")

    shapedirs = shape_components(vertices, faces, weights, joints, tips)
    joint_regressor, tip_regressor = regressors(vertices, weights, joints, tips)
    model = {
        "v_template": vertices.astype(np.float32),
        "faces": faces.astype(np.int32),
        "weights": weights.astype(np.float32),
        "parents": mano_parents(),
        "shapedirs": shapedirs.astype(np.float32),
        "joint_regressor": joint_regressor.astype(np.float32),
        "tip_regressor": tip_regressor.astype(np.float32),
        "source": SOURCE,
        "license": MIT_LICENSE,
    }
    tochhand.validate(model)
    check_shape_space(model)
    return model


def compare(derived, existing):
    """Differences between two models (empty when they agree within CHECK_TOLERANCE)."""
    problems = []
    for name in sorted(set(derived) | set(existing)):
        if name not in derived or name not in existing:
            problems.append("record '%s' is only in the %s model"
                            % (name, "derived" if name in derived else "existing"))
            continue
        a, b = derived[name], existing[name]
        if isinstance(a, str) or isinstance(b, str):
            if a != b:
                problems.append("text record '%s' differs" % name)
        elif np.shape(a) != np.shape(b):
            problems.append("record '%s' has shape %s, derived %s"
                            % (name, list(np.shape(b)), list(np.shape(a))))
        else:
            difference = float(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64)).max())
            if difference > CHECK_TOLERANCE:
                problems.append("record '%s' differs by up to %.3g" % (name, difference))
    return problems


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--glb", required=True, help="path to the package's generic-hand/right.glb")
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument("--out", help="the .tochhand file to write")
    target.add_argument("--check", metavar="EXISTING",
                        help="re-derive and compare with this .tochhand file")
    args = parser.parse_args(argv)
    try:
        model = build(args.glb)
        if args.out:
            tochhand.write(args.out, model)
            print("wrote %s: %d vertices, %d faces" % (args.out, len(model["v_template"]),
                                                      len(model["faces"])))
            return 0
        problems = compare(model, tochhand.read(args.check))
    except (OSError, ConversionError, tochhand.TochHandError) as error:
        print("convert_webxr_hand: error: %s" % error, file=sys.stderr)
        return 2
    if problems:
        print("convert_webxr_hand: %s differs from the re-derived model:\n  %s"
              % (args.check, "\n  ".join(problems)), file=sys.stderr)
        return 1
    print("%s matches the re-derived model" % args.check)
    return 0


if __name__ == "__main__":
    sys.exit(main())
