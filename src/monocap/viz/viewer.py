"""The report's interactive 3D view: the capture's skinned mesh in three.js beside the video.

The page must stay one file that opens offline, so everything is inline: three.js (MIT;
installed by ``make install`` from the npm registry into ``.venv/node/node_modules``, its
licence text shown in the page), the capture as the default ``.glb`` (three.js reads its
first JOINTS set, four influences over joints and helper joints that keep it within
millimetres of the full skinning: :mod:`monocap.export.helpers`) in base64, and
the video frames as JPEG data URIs. three.js ships as ES modules that import each other by
relative paths, which cannot resolve inside a page; a small loader script therefore turns
each module's text into a ``blob:`` URL and points the ``import`` specifiers of the others at
those URLs (the only change made to the library's text), then imports them.

The view opens through the capture camera (the video's field of view and principal point,
at the origin looking down -Z), so the mesh sits where it is in the video frame beside it;
drag to orbit, wheel to zoom, "capture view" to return, the slider or "play" to move in
time. ``window.monocapViewer`` (``ready``, ``show(i)``, ``frames``) lets tests drive it.
"""

from __future__ import annotations

import base64
import html
import json
import logging
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from monocap.body import BodyModel, load_body_model, posed_joints
from monocap.export import glb
from monocap.export.people import merge_glbs
from monocap.export.rig import rig_motion
from monocap.export.sequence import StageSequence, load_sequence
from monocap.io.sources import Frame, FrameSource
from monocap.io.workdir import WorkDir
from monocap.viz.series import stage_people

log = logging.getLogger(__name__)

THREE_VERSION = "0.187.0"
# The library files the page needs, relative to node_modules/three.
THREE_FILES: dict[str, str] = {
    "core": "build/three.core.js",
    "three": "build/three.module.js",
    "bgu": "examples/jsm/utils/BufferGeometryUtils.js",
    "sku": "examples/jsm/utils/SkeletonUtils.js",
    "gltf": "examples/jsm/loaders/GLTFLoader.js",
    "orbit": "examples/jsm/controls/OrbitControls.js",
}
# Video frames embedded beside the 3D view (evenly spaced), and their size.
MAX_FRAMES = 150
VIEW_WIDTH = 480
BACKGROUND = "#20242a"


@dataclass(frozen=True)
class ThreeJs:
    """three.js sources by role (:data:`THREE_FILES`) and its licence text."""

    sources: dict[str, str]
    license: str
    version: str


def node_modules() -> Path:
    """Where ``make install`` puts npm packages: ``$MONOCAP_NODE_MODULES``, else the
    running environment's ``node/node_modules`` (``.venv/node/node_modules``)."""
    env = os.environ.get("MONOCAP_NODE_MODULES")
    return Path(env) if env else Path(sys.prefix) / "node" / "node_modules"


def find_three(folder: Path | None = None) -> ThreeJs | None:
    """three.js from ``folder`` (default :func:`node_modules`), or None when it is absent."""
    root = (folder or node_modules()) / "three"
    try:
        meta = json.loads((root / "package.json").read_text())
        sources = {k: (root / rel).read_text(encoding="utf-8") for k, rel in THREE_FILES.items()}
        return ThreeJs(sources, (root / "LICENSE").read_text(encoding="utf-8"), meta["version"])
    except (OSError, ValueError, KeyError) as err:
        log.info("three.js not found in %s (%s)", root.parent, err)
        return None


def _script_text(text: str) -> str:
    """Text safe inside ``<script type="text/plain">``: no closing tag can occur in it."""
    return text.replace("</script", "<\\/script").replace("<!--", "<\\!--")


def viewer_data(
    model: BodyModel,
    seq: StageSequence,
    camera,
    image_size: tuple[int, int],
    fps: float,
    images: dict[int, str],
) -> tuple[dict, bytes]:
    """The viewer's JSON (frames, times, camera, images) and the capture's ``.glb`` bytes.

    ``images`` maps source frame index -> JPEG data URI (a subset of ``seq.frames``).
    """
    times = (seq.frames - seq.frames[0]) / fps
    motion = rig_motion(model, seq.theta, seq.t, seq.shape(), times)
    w, h = image_size
    yfov = 2.0 * math.atan(h / (2.0 * camera.fy))
    content = glb.GlbContent(
        motion,
        seq.sigma,
        seq.shape(),
        {"monocap": {"stage": seq.stage, "fps": fps}},
        camera=(yfov, (w * camera.fy) / (h * camera.fx)),
        theta=seq.theta,
    )
    root = posed_joints(model, seq.params(0))[int(np.flatnonzero(model.parents < 0)[0])]
    keys = sorted(images)
    # Each exported frame shows the latest embedded video frame at or before it.
    image_of = [max(0, int(np.searchsorted(keys, f, side="right")) - 1) for f in seq.frames]
    data = {
        "frames": [int(f) for f in seq.frames],
        "times": [float(t) for t in times],
        "fps": fps,
        "yfov_deg": math.degrees(yfov),
        "width": VIEW_WIDTH,
        "height": round(VIEW_WIDTH * h / w),
        "depth": float(max(root[2], 0.1)),
        # The principal point's offset from the image centre, in canvas pixels.
        "shift": [
            float((w / 2 - camera.cx) * VIEW_WIDTH / w),
            float((h / 2 - camera.cy) * VIEW_WIDTH / w),
        ],
        "background": BACKGROUND,
        "image_of": image_of if keys else [-1] * len(seq.frames),
        "images": [images[k] for k in keys],
        "image_frames": keys,
    }
    return data, glb.glb_bytes(model, content)


_CSS = """
#mc-viewer .panes{display:flex;gap:12px;align-items:flex-start;flex-wrap:wrap}
#mc-viewer canvas,#mc-viewer img{outline:1px solid #ccc;display:block}
#mc-viewer .controls{margin:6px 0;display:flex;gap:8px;align-items:center}
#mc-viewer input[type=range]{width:360px}
#mc-viewer details{font-size:.8em;margin-top:6px}
"""

# Builds blob: URLs for the three.js modules (pointing their imports at each other's URLs),
# imports them, then starts the view. Classic script: it runs when the page opens.
_LOADER = """
(function () {
  const text = (id) => document.getElementById(id).textContent;
  const url = (s) => URL.createObjectURL(new Blob([s], {type: 'text/javascript'}));
  const q = JSON.stringify;
  const core = url(text('mc-three-core'));
  const three = url(text('mc-three-three').split("'./three.core.js'").join(q(core)));
  const useThree = (s) => s.split("from 'three'").join('from ' + q(three));
  const bgu = url(useThree(text('mc-three-bgu')));
  const sku = url(useThree(text('mc-three-sku')));
  const gltf = url(useThree(text('mc-three-gltf'))
    .split("'../utils/BufferGeometryUtils.js'").join(q(bgu))
    .split("'../utils/SkeletonUtils.js'").join(q(sku)));
  const orbit = url(useThree(text('mc-three-orbit')));
  const status = document.getElementById('mc-status');
  Promise.all([import(three), import(gltf), import(orbit)])
    .then(([THREE, G, O]) => monocapView(THREE, G.GLTFLoader, O.OrbitControls))
    .catch((err) => { status.textContent = '3D view failed: ' + err; });
})();
"""

_APP = """
function monocapView(THREE, GLTFLoader, OrbitControls) {
  const data = JSON.parse(document.getElementById('mc-viewer-data').textContent);
  const canvas = document.getElementById('mc-canvas');
  const img = document.getElementById('mc-frame');
  const slider = document.getElementById('mc-slider');
  const label = document.getElementById('mc-label');
  const status = document.getElementById('mc-status');
  const renderer = new THREE.WebGLRenderer({canvas, antialias: true, preserveDrawingBuffer: true});
  renderer.setPixelRatio(1);
  renderer.setSize(data.width, data.height, false);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(data.background);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x404040, 2.0));
  const sun = new THREE.DirectionalLight(0xffffff, 1.5);
  sun.position.set(0.3, 1.0, 1.0);
  scene.add(sun);
  const camera = new THREE.PerspectiveCamera(data.yfov_deg, data.width / data.height, 0.01, 100);
  // A principal point away from the image centre shifts the view, as the video's lens does.
  camera.setViewOffset(data.width, data.height, data.shift[0], data.shift[1],
                       data.width, data.height);
  const controls = new OrbitControls(camera, canvas);
  const captureView = () => {
    camera.position.set(0, 0, 0);
    controls.target.set(0, 0, -data.depth);
    controls.update();
  };
  const bytes = Uint8Array.from(atob(document.getElementById('mc-glb').textContent.trim()),
                                (c) => c.charCodeAt(0));
  new GLTFLoader().parse(bytes.buffer, '', (gltf) => {
    scene.add(gltf.scene);
    const mixer = new THREE.AnimationMixer(gltf.scene);
    const action = mixer.clipAction(gltf.animations[0]);
    action.setLoop(THREE.LoopOnce, 1);
    action.clampWhenFinished = true;
    action.play();
    let current = 0;
    const draw = () => renderer.render(scene, camera);
    const show = (i) => {
      current = Math.max(0, Math.min(data.frames.length - 1, i | 0));
      mixer.setTime(data.times[current]);
      const k = data.image_of[current];
      img.style.visibility = k < 0 ? 'hidden' : 'visible';
      if (k >= 0) img.src = data.images[k];
      slider.value = current;
      label.textContent = 'frame ' + data.frames[current] + ' (' +
        data.times[current].toFixed(2) + ' s)';
      draw();
    };
    controls.addEventListener('change', draw);
    slider.max = data.frames.length - 1;
    slider.addEventListener('input', () => show(+slider.value));
    document.getElementById('mc-reset').addEventListener('click', () => { captureView(); draw(); });
    let timer = null;
    document.getElementById('mc-play').addEventListener('click', (ev) => {
      if (timer) { clearInterval(timer); timer = null; ev.target.textContent = 'play'; return; }
      ev.target.textContent = 'pause';
      const start = performance.now() - 1000 * data.times[current];
      timer = setInterval(() => {
        const t = (performance.now() - start) / 1000;
        let i = current;
        while (i + 1 < data.times.length && data.times[i + 1] <= t) i++;
        if (t > data.times[data.times.length - 1] + 1 / data.fps) {
          clearInterval(timer); timer = null; ev.target.textContent = 'play';
        }
        if (i !== current) show(i);
      }, 1000 / Math.max(data.fps, 1));
    });
    captureView();
    show(0);
    status.textContent = '';
    window.monocapViewer = {ready: true, show, frames: data.frames};
  }, (err) => { status.textContent = '3D view failed: ' + err; });
}
"""


def viewer_section(data: dict, glb_bytes: bytes, three: ThreeJs) -> str:
    """The report's "3D view" section: markup, styles, the inline library and the data."""
    esc = html.escape
    libs = "\n".join(
        f"<script type='text/plain' id='mc-three-{k}'>{_script_text(src)}</script>"
        for k, src in three.sources.items()
    )
    payload = _script_text(json.dumps(data, separators=(",", ":")))
    return "\n".join(
        [
            f"<style>{_CSS}</style>",
            "<section id='mc-viewer'><h2>3D view</h2>",
            "<p>The fitted mesh through the capture camera, beside the video frame. Drag to "
            "orbit, scroll to zoom, the slider or play to move in time.</p>",
            "<div class='controls'><button id='mc-play'>play</button>"
            "<input type='range' id='mc-slider' min='0' max='0' value='0' step='1'>"
            "<span id='mc-label'></span><button id='mc-reset'>capture view</button></div>",
            "<div class='panes'>"
            f"<canvas id='mc-canvas' width='{data['width']}' height='{data['height']}'></canvas>"
            f"<img id='mc-frame' width='{data['width']}' height='{data['height']}' "
            "alt='video frame'></div>",
            "<p id='mc-status'>loading the 3D view…</p>",
            f"<details><summary>three.js {esc(three.version)} (MIT licence)</summary>"
            f"<pre>{esc(three.license)}</pre></details>",
            "</section>",
            libs,
            "<script type='application/octet-stream' id='mc-glb'>"
            f"{base64.b64encode(glb_bytes).decode()}</script>",
            f"<script type='application/json' id='mc-viewer-data'>{payload}</script>",
            f"<script>{_APP}</script>",
            f"<script>{_LOADER}</script>",
        ]
    )


def frame_images(source: FrameSource | None, frames: np.ndarray, n: int = MAX_FRAMES) -> dict:
    """Source frame index -> JPEG data URI, ``VIEW_WIDTH`` wide, for up to ``n`` of
    ``frames`` spread evenly (none without a readable source)."""
    if source is None or not len(frames):
        return {}
    pick = np.unique(np.linspace(0, len(frames) - 1, min(n, len(frames))).round().astype(int))
    out = {}
    for item in source.iter_frames(sorted(int(frames[i]) for i in pick)):
        if isinstance(item, Frame):
            h, w = item.image.shape[:2]
            small = cv2.resize(item.image, (VIEW_WIDTH, round(VIEW_WIDTH * h / w)))
            ok, buf = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, 80])
            if ok:
                out[item.index] = "data:image/jpeg;base64," + base64.b64encode(buf).decode()
    return out


def people_viewer_data(
    model: BodyModel,
    seqs: list[tuple[int, StageSequence]],
    camera,
    image_size: tuple[int, int],
    fps: float,
    images: dict[int, str],
) -> tuple[dict, bytes]:
    """:func:`viewer_data` of several people ``[(track id, sequence)]``: one ``.glb`` of
    every character on one clock (:func:`monocap.export.people.merge_glbs`; a person who
    enters later starts later) and the frames of them all."""
    frames = np.array(sorted({int(f) for _, seq in seqs for f in seq.frames}))
    t0 = int(frames[0])
    parts, depths, data = [], [], {}
    for pid, seq in seqs:
        data, blob = viewer_data(model, seq, camera, image_size, fps, images)
        parts.append((pid, blob, (int(seq.frames[0]) - t0) / fps))
        depths.append(data["depth"])
    keys = sorted(images)
    image_of = [max(0, int(np.searchsorted(keys, f, side="right")) - 1) for f in frames]
    data = {
        **data,
        "frames": [int(f) for f in frames],
        "times": [float(f - t0) / fps for f in frames],
        "depth": float(min(depths)),
        "image_of": image_of if keys else [-1] * len(frames),
        "people": [int(p) for p, _ in seqs],
    }
    return data, merge_glbs(parts)


def viewer_for_work(work: WorkDir, source: FrameSource | None, stage: str, three: ThreeJs) -> str:
    """The 3D view section for ``stage``'s results in ``work`` (``source`` for the frames);
    with several people (docs/multi.md), every person."""
    people = stage_people(work, stage)
    meta = work.read_meta()
    fps = meta.fps if meta.fps > 0 else 30.0
    if people == [None]:
        seq = load_sequence(work, stage)
        names = seq.names("model")
        model = load_body_model(names[0] if names and names[0] != "adam" else "default")
        data, blob = viewer_data(
            model, seq, meta.camera, meta.image_size, fps, frame_images(source, seq.frames)
        )
        return viewer_section(data, blob, three)
    seqs = [(int(p), load_sequence(work, stage, person=p)) for p in people]
    names = seqs[0][1].names("model")
    model = load_body_model(names[0] if names and names[0] != "adam" else "default")
    frames = np.array(sorted({int(f) for _, seq in seqs for f in seq.frames}))
    data, blob = people_viewer_data(
        model, seqs, meta.camera, meta.image_size, fps, frame_images(source, frames)
    )
    return viewer_section(data, blob, three)
