"""Measure how far engines that read four skinning influences per vertex skin the default model.

Against the model's full skinning (all influences), per reader of four influences:

- *strongest renormalised*: the four strongest of the model's influences, renormalised (what
  an engine does with a file of plain influences, ``--no-helpers``);
- *fitted, no helpers*: the four joints and weights of
  :func:`monocap.export.influences.fit_influences` (``--max-influences 4``);
- *helpers, JOINTS_0*: the default ``.glb``'s first set, with its helper joints
  (:mod:`monocap.export.helpers`), decoded from the written file and played in numpy
  (``tests/export/gltf_player.py``: the node animation, JOINTS_0 / WEIGHTS_0 renormalised as
  three.js does); the same file's reader of all sets is shown as *all sets*.

on:

- the export tests' sequence (``tests/export/export_workdata.known_params``: every joint
  bent by 0.12 rad per axis, six frames), fitted on those frames and the generic poses, as
  ``monocap export`` does;
- held-out random poses of the joints the fit moves (seed ``CHECK_SEED``, not the fitted
  ones), at two amplitudes, with weights fitted on the generic poses only;
- with ``--cmu DIR`` (the CMU data of /work/shared/data, README there), real motion: the
  first take of each CMU test subject (``monocap.mocap.split.TEST_SUBJECTS``), retargeted
  onto the model (``monocap.mocap.retarget``, about 30 frames per take). The helpers are the
  shipped table's (fitted on generic poses at the mean shape, ``tools/fit_helpers.py``), the
  fitted weights on the generic poses only and on the take's frames too (as ``monocap
  export --max-influences 4`` fits them); nothing is chosen on these numbers.

``--between`` (with ``--cmu``) plays the default file half-way between keys of 30 fps
stretches of the test takes, against the interpolated joints' full skinning.
``--choose`` (with ``--cmu``) instead fits the helpers for several targets and measures them
on the first take of each CMU *validation* subject: the table ``TARGET_M`` was chosen from.
The file size and export time of a 300-frame ``.glb`` with and without helpers are printed.

``--fbx`` (with ``--cmu``, in the environment with bpy) measures the ``--max-influences 4``
FBX through Blender (``--validation --helper-keys 1,2``: the choice of ``fbx.HELPER_KEYS``),
and the FBX's size and export time; ``--cost`` prints only the ``.glb``'s size and time table.

``python tools/influence_error.py [--cmu DIR] [--choose | --between | --fbx | --cost]
[--validation] [--helper-keys K[,K...]] [--write]``:
``--write`` puts the tables into docs/export.md between their markers.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "export"))

from export_workdata import known_params  # noqa: E402
from gltf_player import Player, key_times  # noqa: E402

from monocap.body import BodyParams, load_body_model, skin_mesh  # noqa: E402
from monocap.export import glb  # noqa: E402
from monocap.export.helpers import TARGET_M, fit_helpers  # noqa: E402
from monocap.export.influences import (  # noqa: E402
    CHECK_SEED,
    Influences,
    fit_influences,
    skin_with,
    training_poses,
    truncated_influences,
)
from monocap.export.mesh import split_at_seams  # noqa: E402
from monocap.export.rig import rig_motion, to_y_up  # noqa: E402

DOC = REPO / "docs" / "export.md"
MARKERS = {
    "influence-table": ("<!-- influence-table:begin -->", "<!-- influence-table:end -->"),
    "helper-choice": ("<!-- helper-choice:begin -->", "<!-- helper-choice:end -->"),
    "helper-cost": ("<!-- helper-cost:begin -->", "<!-- helper-cost:end -->"),
    "between-keys": ("<!-- between-keys:begin -->", "<!-- between-keys:end -->"),
    "fbx-four": ("<!-- fbx-four:begin -->", "<!-- fbx-four:end -->"),
    "fbx-cost": ("<!-- fbx-cost:begin -->", "<!-- fbx-cost:end -->"),
    "fbx-four-validation": (
        "<!-- fbx-four-validation:begin -->",
        "<!-- fbx-four-validation:end -->",
    ),
    "between-keys-validation": (
        "<!-- between-keys-validation:begin -->",
        "<!-- between-keys-validation:end -->",
    ),
}
FIT_GROUPS = ("torso", "head", "legs", "feet", "arms", "L_hand", "R_hand")
CHOICES = (1.0e-3, 1.5e-3, 2.0e-3, 3.0e-3)
HEADER = [
    "| 4 influences per vertex | max (mm) | 99th percentile (mm) | vertices > 1 mm "
    "| vertices > 3 mm | vertices > 5 mm |",
    "|---|---|---|---|---|---|",
]


def errors_mm(model, params: list[BodyParams], inf) -> np.ndarray:
    """(P, V) distances in mm between ``inf``'s skinning and the full one."""
    return np.array(
        [
            1000 * np.linalg.norm(skin_with(model, p, inf) - skin_mesh(model, p), axis=1)
            for p in params
        ]
    )


def file_errors_mm(model, params: list[BodyParams]) -> tuple[np.ndarray, np.ndarray]:
    """(P, V) distances in mm to the full skinning of the default ``.glb`` of ``params``
    (one shape, no translation, no expression) played from its bytes: JOINTS_0 alone
    renormalised, and all sets; per model vertex (the file's seam copies folded back)."""
    theta = np.stack([p.theta for p in params])
    phi = params[0].phi
    motion = rig_motion(model, theta, np.zeros((len(params), 3)), phi, np.arange(len(params)))
    content = glb.GlbContent(motion, np.zeros((len(params), model.n_expr)), phi, {})
    doc, blob = glb.read_glb(glb.glb_bytes(model, content))
    src = split_at_seams(model).source
    four = np.zeros((len(params), model.n_vertices))
    full = np.zeros((len(params), model.n_vertices))
    times = key_times(doc, blob)
    player = Player(doc, blob)
    for i, p in enumerate(params):
        ours = to_y_up(skin_mesh(model, p))[src]
        for out, played in zip((four, full), player.skinned(times[i], (1, None)), strict=True):
            e = 1000 * np.linalg.norm(played - ours, axis=1)
            np.maximum.at(out[i], src, e)
    return four, full


def row(label: str, e: np.ndarray) -> str:
    worst = e.max(axis=0)  # per vertex, over the poses
    return (
        f"| {label} | {e.max():.{1 if e.max() >= 0.1 else 4}f} | {np.percentile(e, 99):.2f} "
        f"| {int((worst > 1).sum())} | {int((worst > 3).sum())} | {int((worst > 5).sum())} |"
    )


def held_out(model, scale: float, n: int, phi: np.ndarray) -> list[BodyParams]:
    rng = np.random.default_rng(CHECK_SEED)
    free = np.zeros(model.n_joints, bool)
    for g in FIT_GROUPS:
        free[list(model.joint_groups[g])] = True
    out = []
    for _ in range(n):
        theta = np.where(free[:, None], rng.normal(scale=scale, size=(model.n_joints, 3)), 0.0)
        out.append(BodyParams(theta, np.zeros(3), phi, np.zeros(model.n_expr)))
    return out


def first_takes(model, data_dir: Path, subjects) -> list[tuple[str, list[BodyParams]]]:
    """The first take of each subject, retargeted (about 30 frames), as BodyParams lists."""
    from monocap.mocap.cmu import clip_names, load_clip, subject_file
    from monocap.mocap.retarget import retarget_clip

    out = []
    for subject in subjects:
        clip = load_clip(data_dir, clip_names(subject_file(data_dir, subject))[0])
        rc = retarget_clip(model, clip, step=max(1, len(clip.positions) // 30))
        zero = np.zeros(model.n_expr)
        out.append((clip.name, [BodyParams(th, np.zeros(3), rc.phi, zero) for th in rc.theta]))
    return out


def cmu_rows(model, data_dir: Path, generic: np.ndarray, trunc) -> list[str]:
    from monocap.mocap.split import TEST_SUBJECTS

    errs: dict[str, list[np.ndarray]] = {k: [] for k in ("trunc", "generic", "own", "h", "all")}
    for _, params in first_takes(model, data_dir, TEST_SUBJECTS):
        phi = params[0].phi
        theta = np.stack([p.theta for p in params])
        own = fit_influences(model, phi, 4, np.concatenate([theta, generic]))
        errs["trunc"].append(errors_mm(model, params, trunc))
        errs["generic"].append(errors_mm(model, params, fit_influences(model, phi, 4, generic)))
        errs["own"].append(errors_mm(model, params, own))
        four, full = file_errors_mm(model, params)
        errs["h"].append(four)
        errs["all"].append(full)
    k = sum(len(e) for e in errs["trunc"])
    label = f"CMU test subjects' first takes ({len(TEST_SUBJECTS)} takes, {k} frames)"
    return [
        row(f"{label}, strongest renormalised", np.concatenate(errs["trunc"])),
        row(f"{label}, fitted on generic poses, no helpers", np.concatenate(errs["generic"])),
        row(
            f"{label}, fitted on the take too, no helpers (`--max-influences 4`)",
            np.concatenate(errs["own"]),
        ),
        row(f"{label}, **helpers, JOINTS_0 (default file)**", np.concatenate(errs["h"])),
        row(f"{label}, default file, all sets", np.concatenate(errs["all"])),
    ]


def table(n: int = 4, cmu: Path | None = None) -> str:
    model = load_body_model()
    seq = [known_params(model, i) for i in range(6)]
    phi = seq[0].phi
    generic = training_poses(model)
    trunc = truncated_influences(model, n)
    lines = list(HEADER)
    fitted = fit_influences(
        model, phi, n, np.concatenate([np.stack([p.theta for p in seq]), generic])
    )
    zero_t = [BodyParams(p.theta, np.zeros(3), p.phi, np.zeros(model.n_expr)) for p in seq]
    four, full = file_errors_mm(model, zero_t)
    lines.append(row("test sequence, strongest renormalised", errors_mm(model, seq, trunc)))
    lines.append(row("test sequence, fitted, no helpers", errors_mm(model, seq, fitted)))
    lines.append(row("test sequence, **helpers, JOINTS_0 (default file)**", four))
    lines.append(row("test sequence, default file, all sets", full))
    generic_fit = fit_influences(model, phi, n, generic)
    for scale in (0.12, 0.3):
        poses = held_out(model, scale, 24, phi)
        label = f"held-out poses {scale} rad"
        lines.append(row(f"{label}, strongest renormalised", errors_mm(model, poses, trunc)))
        lines.append(row(f"{label}, fitted, no helpers", errors_mm(model, poses, generic_fit)))
        lines.append(row(f"{label}, **helpers, JOINTS_0**", file_errors_mm(model, poses)[0]))
    if cmu is not None:
        lines += cmu_rows(model, cmu, generic, trunc)
    return "\n".join(lines)


def choice_table(cmu: Path) -> str:
    """Helpers fitted for each target in CHOICES, measured on the validation subjects."""
    from monocap.mocap.split import VALIDATION_SUBJECTS

    model = load_body_model()
    takes = first_takes(model, cmu, VALIDATION_SUBJECTS)
    k = sum(len(p) for _, p in takes)
    lines = [
        f"| helper fit target (mm) | helpers | CMU validation subjects' first takes "
        f"({len(takes)} takes, {k} frames): max (mm) | 99th percentile (mm) "
        "| vertices > 1 mm | vertices > 3 mm |",
        "|---|---|---|---|---|---|",
    ]
    n_j = model.n_joints
    for target in CHOICES:
        fit = fit_helpers(model, np.zeros(model.n_shape), training_poses(model), target_m=target)
        inf = Influences(np.tile(np.arange(n_j), (model.n_vertices, 1)), fit.effective_weights(n_j))
        e = np.concatenate([errors_mm(model, params, inf) for _, params in takes])
        worst = e.max(axis=0)
        mark = " (shipped)" if target == TARGET_M else ""
        lines.append(
            f"| {1000 * target:.1f}{mark} | {len(fit.coeff)} | {e.max():.2f} "
            f"| {np.percentile(e, 99):.2f} | {int((worst > 1).sum())} | {int((worst > 3).sum())} |"
        )
    return "\n".join(lines)


def cost_table(n_frames: int = 300) -> str:
    """Size and export time of an ``n_frames`` .glb of the test motion, with and without."""
    model = load_body_model()
    seq = [known_params(model, i) for i in range(n_frames)]
    theta = np.stack([p.theta for p in seq])
    motion = rig_motion(
        model, theta, np.stack([p.t for p in seq]), seq[0].phi, np.arange(n_frames) / 30.0
    )
    sigma = np.stack([p.sigma for p in seq])
    lines = [
        f"| `.glb` of {n_frames} frames | file (MB) | animation per frame (kB) "
        "| export CPU time (s) |",
        "|---|---|---|---|",
    ]
    for label, helpers in (("plain influences (`--no-helpers`)", False), ("with helpers", True)):
        sizes = []
        for f in (1, n_frames):
            content = glb.GlbContent(
                rig_motion_slice(motion, f), sigma[:f], seq[0].phi, {}, helpers=helpers
            )
            # CPU time of this process: wall time on a shared machine says more of the
            # others' load than of the export.
            start = time.process_time()
            sizes.append(len(glb.glb_bytes(model, content)))
            elapsed = time.process_time() - start
        per_frame = (sizes[1] - sizes[0]) / (n_frames - 1) / 1000
        lines.append(f"| {label} | {sizes[1] / 1e6:.2f} | {per_frame:.1f} | {elapsed:.1f} |")
    return "\n".join(lines)


def rig_motion_slice(motion, n: int):
    from dataclasses import replace

    return replace(
        motion,
        rotations=motion.rotations[:n],
        root_positions=motion.root_positions[:n],
        times=motion.times[:n],
    )


# Where between two keys the players are sampled: at a display rate of four times the keys'
# (120 Hz for 30 fps keys) a player draws these fractions of the key interval.
BETWEEN = (0.25, 0.5, 0.75)
# Readers of the default file between keys: JOINTS_0 alone (three.js, Unity at 4 bones),
# the first two sets (8 influences: Godot, Unity at 8 through glTFast) and all sets.
READERS = ((1, "**helpers, JOINTS_0 (default file)**"), (2, "first two sets"), (None, "all sets"))


def _subjects(validation: bool) -> tuple[str, ...]:
    from monocap.mocap.split import TEST_SUBJECTS, VALIDATION_SUBJECTS

    return tuple(VALIDATION_SUBJECTS if validation else TEST_SUBJECTS)


def middle_keys(model, data_dir: Path, subject: str, rate: float, n_keys: int):
    """The retargeted clip and its motion (keys at ``rate``, times from 0) of ``n_keys``
    frames from the middle of ``subject``'s first take."""
    from dataclasses import replace

    from monocap.mocap.cmu import clip_names, load_clip, subject_file
    from monocap.mocap.retarget import retarget_clip

    clip = load_clip(data_dir, clip_names(subject_file(data_dir, subject))[0])
    step = max(1, round(clip.fps / rate))
    mid = max(0, len(clip.positions) // 2 - n_keys * step // 2)
    cut = slice(mid, mid + n_keys * step, step)
    part = replace(clip, positions=clip.positions[cut], rotations=clip.rotations[cut])
    rc = retarget_clip(model, part)
    n = len(rc.theta)
    return rc, rig_motion(model, rc.theta, np.zeros((n, 3)), rc.phi, np.arange(n) / rate)


def between_table(
    data_dir: Path,
    rate: float = 30.0,
    n_keys: int = 31,
    validation: bool = False,
    helper_keys: int = glb.HELPER_KEYS,
) -> str:
    """Between keys, players interpolate every node (translations and scales lerped,
    rotations slerped, as ``tests/export/gltf_player.py`` and three.js do): the default file
    played at :data:`BETWEEN` of each key interval, by each of :data:`READERS`, against the
    full skinning of the interpolated joints (the ``--no-helpers`` file played at the same
    times, all its sets), on ``n_keys`` consecutive frames at ``rate`` from the middle of
    each CMU test subject's first take (``validation``: each validation subject's), with
    ``helper_keys`` helper keys per key interval."""
    subjects = _subjects(validation)
    model = load_body_model()
    src = split_at_seams(model).source
    errs: list[list[np.ndarray]] = [[] for _ in READERS]
    for subject in subjects:
        rc, motion = middle_keys(model, data_dir, subject, rate, n_keys)
        n = len(rc.theta)
        files = []
        for helpers in (True, False):
            content = glb.GlbContent(
                motion,
                np.zeros((n, model.n_expr)),
                rc.phi,
                {},
                helpers=helpers,
                helper_keys=helper_keys,
            )
            files.append(glb.read_glb(glb.glb_bytes(model, content)))
        player, plain = (Player(*f) for f in files)
        readers = tuple(sets for sets, _ in READERS)
        for k in range(n - 1):
            for u in BETWEEN:
                t = (k + u) / rate
                ref = plain.skinned(t)[0]
                for out, played in zip(errs, player.skinned(t, readers), strict=True):
                    e = 1000 * np.linalg.norm(played - ref, axis=1)
                    per_vertex = np.zeros(model.n_vertices)
                    np.maximum.at(per_vertex, src, e)
                    out.append(per_vertex)
    side = "validation" if validation else "test"
    label = (
        f"CMU {side} subjects' first takes between keys ({len(subjects)} takes, "
        f"{len(errs[0])} times at {', '.join(f'{u:g}' for u in BETWEEN)} of the key "
        f"interval, keys at {rate:g} fps, {helper_keys} helper key(s) per interval)"
    )
    return "\n".join(
        HEADER
        + [row(f"{label}, {name}", np.array(e)) for e, (_, name) in zip(errs, READERS, strict=True)]
    )


# Where Blender is sampled in the FBX check: every key, and where a 120 Hz display draws
# between 30 fps keys (as :data:`BETWEEN` for the glTF players).
FBX_AT = (0.0,) + BETWEEN


def _blender_meshes(bpy, path: Path, model, phi: np.ndarray, n: int) -> tuple[np.ndarray, float]:
    """(n, len(FBX_AT), V, 3) metres, Z-up: the FBX's mesh as Blender's importer and
    evaluation show it, per model vertex, at each key and at the fractions :data:`FBX_AT`
    of the interval to the next (for the last key, that key). Vertices are matched to the
    model's by their rest positions (the mesh before the armature, shape ``phi``: seam
    copies share a position); also the largest distance of that match, metres."""
    from scipy.spatial import cKDTree

    from monocap.body import rest_vertices
    from monocap.export.rig import Z_UP

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.fbx(filepath=str(path))
    obj = next(o for o in bpy.data.objects if o.type == "MESH" and o.data.shape_keys)
    arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    start = round(arm.animation_data.action.frame_range[0])
    world = np.array(obj.matrix_world)
    rest = np.empty(len(obj.data.vertices) * 3)
    obj.data.vertices.foreach_get("co", rest)
    rest = rest.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
    ours = rest_vertices(model, phi) @ Z_UP.T
    dist, match = cKDTree(ours).query(rest)
    out = np.zeros((n, len(FBX_AT), model.n_vertices, 3))
    for k in range(n):
        for i, u in enumerate(FBX_AT):
            bpy.context.scene.frame_set(start + k, subframe=u if k < n - 1 else 0.0)
            ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
            mesh = ev.to_mesh()
            co = np.empty(len(mesh.vertices) * 3)
            mesh.vertices.foreach_get("co", co)
            ev.to_mesh_clear()
            out[k, i][match] = co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
    return out, float(dist.max())


def _four_content(model, motion, phi, helper_keys: int, n: int):
    """What ``monocap export --to X.fbx --max-influences 4`` builds its ``.glb`` from."""
    return glb.GlbContent(
        motion,
        np.zeros((n, model.n_expr)),
        phi,
        {},
        max_influences=4,
        helper_four=True,
        helper_keys=helper_keys,
    )


def fbx_table(
    data_dir: Path,
    rate: float = 30.0,
    n_keys: int = 31,
    validation: bool = False,
    helper_keys: tuple[int, ...] | None = None,
) -> str:
    """The FBX for readers of four influences (``--max-influences 4``: the helper joints as
    bones, four influences through them) through Blender: written by Blender's FBX exporter
    (``monocap.export.fbx``, helpers and FBX keyed ``k`` times per frame for each ``k`` of
    ``helper_keys``, default the shipped ``fbx.HELPER_KEYS``), imported back by its FBX
    importer and evaluated at every key and at :data:`BETWEEN` of each key interval, against
    the plain FBX (every influence: exact) keyed as often, evaluated at the same times
    (Blender interpolates the joints of both alike), on ``n_keys`` frames at ``rate`` from
    the middle of each CMU test (``validation``) subject's first take. Blender at 4
    influences is the stand-in for Unity at 4 bones, which cannot run here."""
    import tempfile

    from monocap.export import fbx

    bpy = fbx.require_bpy()
    keys = helper_keys or (fbx.HELPER_KEYS,)
    subjects = _subjects(validation)
    model = load_body_model()
    at_keys: dict[int, list[np.ndarray]] = {k: [] for k in keys}
    between: dict[int, list[np.ndarray]] = {k: [] for k in keys}
    offset = 0.0
    for subject in subjects:
        rc, motion = middle_keys(model, data_dir, subject, rate, n_keys)
        n = len(rc.theta)
        plain_content = glb.GlbContent(
            motion, np.zeros((n, model.n_expr)), rc.phi, {}, helpers=False
        )
        with tempfile.TemporaryDirectory() as tmp:
            for k in keys:
                # The reference keyed as often: Blender interpolates its joints as the
                # four-influence file's (nlerp between keys; far apart on fast motion).
                played = {}
                for name, content in (
                    ("plain", plain_content),
                    ("four", _four_content(model, motion, rc.phi, k, n)),
                ):
                    path = Path(tmp) / f"{name}{k}.fbx"
                    fbx.glb_to_fbx(glb.glb_bytes(model, content), path, rate, n, keys_per_frame=k)
                    played[name], d = _blender_meshes(bpy, path, model, rc.phi, n)
                    offset = max(offset, d)
                e = 1000 * np.linalg.norm(played["four"] - played["plain"], axis=3)
                at_keys[k].append(e[:, 0])
                between[k].append(e[:-1, 1:].reshape(-1, model.n_vertices))
    side = "validation" if validation else "test"
    label = f"CMU {side} subjects' first takes ({len(subjects)} takes, keys at {rate:g} fps"
    print(f"(rest positions matched to the model's within {1000 * offset:.4f} mm)")
    fractions = ", ".join(f"{u:g}" for u in BETWEEN)
    rows = []
    for k in keys:
        name = f"{label}, FBX `--max-influences 4` keyed {k}x per frame, in Blender)"
        rows.append(row(f"{name}, at the keys", np.concatenate(at_keys[k])))
        rows.append(
            row(
                f"{name}, between keys (at {fractions} of the interval)",
                np.concatenate(between[k]),
            )
        )
    return "\n".join(HEADER + rows)


def fbx_cost_table(n_frames: int = 300, rate: float = 30.0) -> str:
    """Size and export CPU time (this process, Blender included) of an ``n_frames`` FBX of
    the test motion: every influence, and ``--max-influences 4`` keyed once and
    ``fbx.HELPER_KEYS`` times per frame."""
    import tempfile

    from monocap.export import fbx

    fbx.require_bpy()
    model = load_body_model()
    seq = [known_params(model, i) for i in range(n_frames)]
    theta = np.stack([p.theta for p in seq])
    motion = rig_motion(
        model, theta, np.stack([p.t for p in seq]), seq[0].phi, np.arange(n_frames) / rate
    )
    sigma = np.stack([p.sigma for p in seq])
    lines = [
        f"| `.fbx` of {n_frames} frames | file (MB) | export CPU time (s) |",
        "|---|---|---|",
    ]
    variants = [("every influence (default)", {"helpers": False}, 1)] + [
        (
            f"`--max-influences 4`, keyed {k}x per frame"
            + (" (shipped)" if k == fbx.HELPER_KEYS else ""),
            {"max_influences": 4, "helper_four": True, "helper_keys": k},
            k,
        )
        for k in sorted({1, fbx.HELPER_KEYS})
    ]
    with tempfile.TemporaryDirectory() as tmp:
        for label, kw, k in variants:
            path = Path(tmp) / "capture.fbx"
            start = time.process_time()
            content = glb.GlbContent(motion, sigma, seq[0].phi, {}, **kw)
            fbx.glb_to_fbx(glb.glb_bytes(model, content), path, rate, n_frames, keys_per_frame=k)
            elapsed = time.process_time() - start
            size = path.stat().st_size
            lines.append(f"| {label} | {size / 1e6:.2f} | {elapsed:.1f} |")
    return "\n".join(lines)


def write(name: str, text: str) -> None:
    begin, end = MARKERS[name]
    doc = DOC.read_text()
    head, rest = doc.split(begin)
    _, tail = rest.split(end)
    DOC.write_text(f"{head}{begin}\n{text}\n{end}{tail}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="update docs/export.md")
    ap.add_argument("--cmu", type=Path, help="CMU data folder: add rows on real motion")
    ap.add_argument("--choose", action="store_true", help="the target choice on validation")
    ap.add_argument("--between", action="store_true", help="between keys")
    ap.add_argument("--fbx", action="store_true", help="the 4-influence FBX through Blender")
    ap.add_argument("--cost", action="store_true", help="only the helpers' size and time")
    ap.add_argument(
        "--validation", action="store_true", help="with --between: the validation subjects"
    )
    ap.add_argument(
        "--helper-keys",
        default=None,
        help="with --between or --fbx: helper keys per key interval, or several (1,2): one "
        "table (default: the shipped glb.HELPER_KEYS, fbx.HELPER_KEYS)",
    )
    args = ap.parse_args()
    if (args.choose or args.between or args.fbx) and args.cmu is None:
        ap.error("--choose, --between and --fbx need --cmu")
    if args.choose:
        out = {"helper-choice": choice_table(args.cmu)}
    elif args.cost:
        out = {"helper-cost": cost_table()}
    elif args.fbx:
        name = "fbx-four-validation" if args.validation else "fbx-four"
        keys = tuple(int(k) for k in args.helper_keys.split(",")) if args.helper_keys else None
        out = {name: fbx_table(args.cmu, validation=args.validation, helper_keys=keys)}
        if not args.validation:
            out["fbx-cost"] = fbx_cost_table()
    elif args.between:
        name = "between-keys-validation" if args.validation else "between-keys"
        tables = [
            between_table(args.cmu, validation=args.validation, helper_keys=int(k))
            for k in (args.helper_keys or str(glb.HELPER_KEYS)).split(",")
        ]
        # One header, then each setting's rows.
        out = {name: "\n".join([tables[0]] + [t.split("\n", 2)[2] for t in tables[1:]])}
    else:
        out = {"influence-table": table(cmu=args.cmu), "helper-cost": cost_table()}
    for name, text in out.items():
        print(text, end="\n\n")
        if args.write:
            write(name, text)


if __name__ == "__main__":
    main()
