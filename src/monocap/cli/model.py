"""``monocap model info`` and ``monocap model export-rest``: look at a body model."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from monocap.cli.common import ModelDirOpt, ModelOpt
from monocap.cli.errors import handle_errors
from monocap.errors import UsageError


def parse_floats(text: str | None, size: int, what: str) -> np.ndarray:
    """A comma-separated list of at most ``size`` floats, zero-padded to ``size``."""
    out = np.zeros(size)
    if not text:
        return out
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError as err:
        raise UsageError(f"--{what} must be comma-separated numbers, not {text!r}") from err
    if len(values) > size:
        raise UsageError(f"--{what} has {len(values)} values; the model has {size}")
    out[: len(values)] = values
    return out


@handle_errors
def info(model: ModelOpt = "default", model_dir: ModelDirOpt = None) -> None:
    """Print the model's joints, keypoints, bases and source."""
    from monocap.body import load_body_model

    m = load_body_model(model, model_dir)
    typer.echo(f"model {m.name}: {m.source}")
    typer.echo(f"  mesh: {m.n_vertices} vertices, {len(m.faces)} triangles, {len(m.uv)} uv coords")
    typer.echo(
        f"  shape basis S = {m.n_shape}; expression basis E = {m.n_expr} "
        f"on {len(m.expr_vertices)} vertices"
    )
    if m.n_expr:
        typer.echo(f"  expressions: {', '.join(m.expr_names)}")
    typer.echo(f"  joints J = {m.n_joints}:")
    for j, name in enumerate(m.joint_names):
        parent = m.joint_names[m.parents[j]] if m.parents[j] >= 0 else "-"
        typer.echo(f"    {j:3d} {name:<16} parent {parent}")
    typer.echo("  joint groups (free for the fitter):")
    for g, joints in m.joint_groups.items():
        typer.echo(f"    {g:<8} {len(joints):3d}: {', '.join(m.joint_names[j] for j in joints)}")
    typer.echo(
        f"  coupled joints: {len(m.coupling_dst)} terms "
        f"({', '.join(sorted({m.joint_names[d] for d in m.coupling_dst}))})"
    )
    typer.echo("  keypoint groups:")
    for g, kp in m.keypoints.items():
        typer.echo(f"    {g:<7} {len(kp.names):3d}: {', '.join(kp.names)}")
    typer.echo(
        "  pose prior blocks: "
        + ", ".join(f"{n} ({len(b.joints)} joints)" for n, b in m.prior.items())
    )


@handle_errors
def export_rest(
    out: Annotated[Path, typer.Argument(help="Output mesh (.obj, .ply, .glb, ...).")],
    phi: Annotated[str | None, typer.Option(help="Shape coefficients, comma-separated.")] = None,
    sigma: Annotated[
        str | None, typer.Option(help="Expression coefficients, comma-separated.")
    ] = None,
    model: ModelOpt = "default",
    model_dir: ModelDirOpt = None,
) -> None:
    """Write the rest-pose mesh for a shape (and expression), with UVs, to look at."""
    import trimesh

    from monocap.body import load_body_model, rest_vertices
    from monocap.body.mesh import split_uv_seams

    m = load_body_model(model, model_dir)
    verts = rest_vertices(
        m, parse_floats(phi, m.n_shape, "phi"), parse_floats(sigma, m.n_expr, "sigma")
    )
    if len(m.uv):
        vertex_of, uv_of, faces = split_uv_seams(m.faces, m.uv_faces)
        visual = trimesh.visual.TextureVisuals(uv=m.uv[uv_of])
        mesh = trimesh.Trimesh(verts[vertex_of], faces, visual=visual, process=False)
    else:
        mesh = trimesh.Trimesh(verts, m.faces, process=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    mesh.export(out)
    typer.echo(f"wrote {out} ({len(mesh.vertices)} vertices, {len(mesh.faces)} triangles)")


def register(app: typer.Typer) -> None:
    sub = typer.Typer(help="Inspect the body model.", no_args_is_help=True)
    sub.command("info")(info)
    sub.command("export-rest")(export_rest)
    app.add_typer(sub, name="model")
