"""Several people in one export (docs/multi.md, "export"): one GLB of many characters, or
a file per person.

:func:`merge_glbs` puts the GLBs of several people, each a complete skinned character as
:func:`monocap.export.glb.glb_bytes` writes it, into one file: every person's nodes, mesh,
skin, material, texture and accessors are kept and renumbered, the person's mesh node (a
scene root, as glTF wants a skinned mesh's node) is named ``person <ID>``, and all channels
form one animation
on a shared clock (each person's keys shifted by its start time, so people who enter later
move later). Pure functions on bytes.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

from monocap.export.glb import pack_glb, read_glb

# Lists of a glTF document renumbered when documents are merged.
_LISTS = (
    "nodes",
    "meshes",
    "skins",
    "materials",
    "textures",
    "samplers",
    "images",
    "accessors",
    "bufferViews",
    "cameras",
)
_FLOAT = 5126


def person_path(target: Path, person: int) -> Path:
    """The file of one person of an export of several: ``NAME_person<ID>.EXT``."""
    target = Path(target)
    return target.with_name(f"{target.stem}_person{int(person)}{target.suffix}")


def _texture_refs(material: dict[str, Any], shift: int) -> dict[str, Any]:
    """A material with every ``{"index": texture}`` reference moved by ``shift``."""
    out: dict[str, Any] = {}
    for key, value in material.items():
        if isinstance(value, dict):
            value = _texture_refs(value, shift)
            if key.endswith("Texture") and "index" in value:
                value["index"] += shift
        out[key] = value
    return out


def _shift_times(doc: dict[str, Any], blob: bytearray, base: int, seconds: float) -> None:
    """Add ``seconds`` to every animation input (key times) of ``doc``, whose buffer views
    start at ``base`` in ``blob``; each accessor once, its min and max too."""
    if seconds == 0:
        return
    done: set[int] = set()
    for anim in doc.get("animations", []):
        for sampler in anim["samplers"]:
            a = sampler["input"]
            if a in done:
                continue
            done.add(a)
            acc = doc["accessors"][a]
            if acc.get("componentType") != _FLOAT or acc.get("type") != "SCALAR":
                raise ValueError("animation input accessor is not scalar float")
            view = doc["bufferViews"][acc["bufferView"]]
            start = base + view.get("byteOffset", 0) + acc.get("byteOffset", 0)
            stride = view.get("byteStride", 4)
            for k in range(acc["count"]):
                (t,) = struct.unpack_from("<f", blob, start + k * stride)
                struct.pack_into("<f", blob, start + k * stride, t + seconds)
            for bound in ("min", "max"):
                if bound in acc:
                    acc[bound] = [v + seconds for v in acc[bound]]


def merge_glbs(parts: list[tuple[int, bytes, float]]) -> bytes:
    """One GLB holding every ``(person id, GLB bytes, start seconds)`` character (module
    docstring). The first part's asset and scene extras are kept; the asset's
    ``extras.monocap.people`` lists the ids in order and each person's mesh node's extras
    hold its own ``monocap`` extras (stage, frames, gaps) and ``monocap_person``."""
    if not parts:
        raise ValueError("nothing to merge")
    out: dict[str, Any] = {k: [] for k in _LISTS}
    scene_nodes: list[int] = []
    channels: list[dict[str, Any]] = []
    samplers: list[dict[str, Any]] = []
    blob = bytearray()
    first_doc: dict[str, Any] | None = None
    for pid, data, start in parts:
        doc, bin_chunk = read_glb(data)
        first_doc = first_doc or doc
        off = {k: len(out[k]) for k in _LISTS}
        blob += b"\0" * (-len(blob) % 8)
        base = len(blob)
        blob += bin_chunk
        _shift_times(doc, blob, base, float(start))
        for v in doc.get("bufferViews", []):
            out["bufferViews"].append(
                {**v, "buffer": 0, "byteOffset": v.get("byteOffset", 0) + base}
            )
        for a in doc.get("accessors", []):
            a = dict(a)
            if "bufferView" in a:
                a["bufferView"] += off["bufferViews"]
            if "sparse" in a:
                sp = {k: dict(v) if isinstance(v, dict) else v for k, v in a["sparse"].items()}
                for part in ("indices", "values"):
                    sp[part]["bufferView"] += off["bufferViews"]
                a["sparse"] = sp
            out["accessors"].append(a)
        for im in doc.get("images", []):
            im = dict(im)
            if "bufferView" in im:
                im["bufferView"] += off["bufferViews"]
            out["images"].append(im)
        out["samplers"] += [dict(s) for s in doc.get("samplers", [])]
        for t in doc.get("textures", []):
            t = dict(t)
            for key, kind in (("sampler", "samplers"), ("source", "images")):
                if key in t:
                    t[key] += off[kind]
            out["textures"].append(t)
        out["materials"] += [_texture_refs(m, off["textures"]) for m in doc.get("materials", [])]
        for mesh in doc.get("meshes", []):
            prims = []
            for p in mesh["primitives"]:
                p = dict(p)
                p["attributes"] = {k: v + off["accessors"] for k, v in p["attributes"].items()}
                if "indices" in p:
                    p["indices"] += off["accessors"]
                if "material" in p:
                    p["material"] += off["materials"]
                if "targets" in p:
                    p["targets"] = [
                        {k: v + off["accessors"] for k, v in t.items()} for t in p["targets"]
                    ]
                prims.append(p)
            out["meshes"].append({**mesh, "primitives": prims})
        for skin in doc.get("skins", []):
            skin = dict(skin)
            skin["joints"] = [j + off["nodes"] for j in skin["joints"]]
            if "skeleton" in skin:
                skin["skeleton"] += off["nodes"]
            if "inverseBindMatrices" in skin:
                skin["inverseBindMatrices"] += off["accessors"]
            out["skins"].append(skin)
        out["cameras"] += [dict(c) for c in doc.get("cameras", [])]
        for node in doc.get("nodes", []):
            node = dict(node)
            for key in ("mesh", "skin", "camera"):
                if key in node:
                    node[key] += off[key + ("es" if key == "mesh" else "s")]
            if "children" in node:
                node["children"] = [c + off["nodes"] for c in node["children"]]
            out["nodes"].append(node)
        for anim in doc.get("animations", []):
            s0 = len(samplers)
            for s in anim["samplers"]:
                s = dict(s)
                s["input"] += off["accessors"]
                s["output"] += off["accessors"]
                samplers.append(s)
            for c in anim["channels"]:
                target = {**c["target"], "node": c["target"]["node"] + off["nodes"]}
                channels.append({**c, "sampler": c["sampler"] + s0, "target": target})
        roots = [n + off["nodes"] for n in doc["scenes"][doc.get("scene", 0)]["nodes"]]
        extras = {**doc.get("asset", {}).get("extras", {}), "monocap_person": pid}
        for n in roots:
            # A skinned mesh's node must stay a scene root (glTF): it carries the name.
            if "mesh" in out["nodes"][n]:
                out["nodes"][n].update(name=f"person {pid}", extras=extras)
        scene_nodes += roots
    assert first_doc is not None
    asset = dict(first_doc["asset"])
    extras = dict(asset.get("extras", {}))
    extras["monocap"] = {**extras.get("monocap", {}), "people": [p for p, _, _ in parts]}
    asset["extras"] = extras
    scene = dict(first_doc["scenes"][first_doc.get("scene", 0)])
    scene["nodes"] = scene_nodes
    doc_out: dict[str, Any] = {"asset": asset, "scene": 0, "scenes": [scene]}
    doc_out.update({k: v for k, v in out.items() if v})  # glTF forbids empty lists
    if channels:
        doc_out["animations"] = [{"name": "capture", "samplers": samplers, "channels": channels}]
    doc_out["buffers"] = [{"byteLength": len(blob)}]
    return pack_glb(doc_out, bytes(blob))
