"""Train the 2D-to-3D lifter (src/monocap/data/lifter.onnx) on CMU motion; seeded, CPU.

Inputs: the posed CMU keypoints of ``tools/lifter_data.py`` (``--data``: train.npz for
training, validation.npz to choose the weights; test.npz is never read here) and the
detector's noise model of ``tools/detector_noise.py`` (``--noise``).

Each training sample is drawn afresh: a piece, a centre frame and a playback rate (0.4-1.25
CMU frames per video frame, i.e. 19-60 fps video; window frames are interpolated), an optional
mirror image (x negated, left and right swapped), and a random camera: azimuth all round,
elevation -10..40 degrees, distance 1.8-10 m (log-uniform), aimed near the person with a small
roll. Projected to normalised image coordinates, the keypoints get the detector's noise:
per-keypoint Gaussian errors in box units scaled to the measured medians (half of the
variance shared by the window, half per frame), rarer large outliers, confidences drawn like
the detector's, lower confidence with larger error, dropout of single keypoints, whole frames
and the legs (upper-body shots), and left/right swaps. A quarter of the samples are exact.
Then :func:`monocap.lift.normalise.normalise` (the runtime's own code) makes the inputs.

The network (module :class:`Net`): the flattened window and log(box scale) through a linear
layer, two residual blocks (Linear-LayerNorm-ReLU, width ``--width``), and heads for the P part
directions (normalised in the graph), their confidences (sigmoid; trained to predict
``exp(-angle^2 / 2 (20 deg)^2)`` of its own error) and the K root-relative keypoints (metres).
Loss: mean keypoint distance (m) + ``--dir-weight`` x (1 - cos) of the directions (fit's POF
term is ``c (1 - d . P)``, the same) + 0.1 x the confidence BCE. AdamW, one-cycle learning
rate over ``--steps``; an exponential moving average of the weights (``--ema``) is evaluated
on the VALIDATION subjects every ``--eval-every`` steps and the one with the lowest score
(noisy inputs: keypoint distance in m + (1 - cos)) is kept (and exported to ``--checkpoint``
as it goes, so a run cut short still yields weights).

Real detections (``--detected``, ``tools/lifter_detected.py pack`` of ``monocap synth`` renders
of TRAIN subjects detected by the default detector): ``--detected-fraction`` of every batch are
their windows (the detected 2D as input, the exact truth as target, the same normalisation,
half mirrored, rolled by N(0, 4 deg)) beside the modelled-noise windows. ``--detected-val`` (the
same of the VALIDATION renders of tools/val_sequences.py) is evaluated at every evaluation and
added to the score that picks the weights. ``--init`` starts from the weights of a network this
tool exported (fine-tuning; step 0 evaluates it, so the result is never worse by that score);
the provenance then records that network's command, commit and minutes. ``--last`` also
exports the weights of the last step.

Usage: ``python tools/train_lifter.py --data build/lifter-data --out src/monocap/data/lifter.onnx``
"""

from __future__ import annotations

import argparse
import copy
import json
import logging
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
from lifter_samples import Detected, NoiseModel, Pieces, concat_batches, make_batch
from torch import nn

from monocap.lift import normalise as nz
from monocap.lift.runtime import FORMAT, INPUTS, OUTPUTS

log = logging.getLogger("train_lifter")

K, P = nz.N_KEYPOINTS, nz.N_PARTS
CONF_SIGMA = math.radians(20.0)
WORKER_NICE = 15


# ----------------------------------------------------------------------------- network
class Block(nn.Module):
    def __init__(self, width: int) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(width, width),
            nn.LayerNorm(width),
            nn.ReLU(),
            nn.Linear(width, width),
            nn.LayerNorm(width),
            nn.ReLU(),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.net(x)


class Net(nn.Module):
    """window (N, T, K, 3), log_scale (N, 1) -> directions, confidence, keypoints."""

    def __init__(self, window: int, width: int, blocks: int) -> None:
        super().__init__()
        self.window = window
        self.inp = nn.Sequential(
            nn.Linear(window * K * 3 + 1, width), nn.LayerNorm(width), nn.ReLU()
        )
        self.blocks = nn.Sequential(*[Block(width) for _ in range(blocks)])
        self.head = nn.Linear(width, P * 3 + P + K * 3)

    def forward(self, window: torch.Tensor, log_scale: torch.Tensor):
        x = torch.cat([window.reshape(window.shape[0], -1), log_scale], dim=1)
        h = self.blocks(self.inp(x))
        out = self.head(h)
        n = out.shape[0]
        dirs = out[:, : P * 3].reshape(n, P, 3)
        dirs = dirs / torch.sqrt((dirs * dirs).sum(-1, keepdim=True) + 1e-9)
        conf = torch.sigmoid(out[:, P * 3 : P * 4])
        kps = out[:, P * 4 :].reshape(n, K, 3)
        return dirs, conf, kps


def losses(net: Net, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    dirs, conf, kps = net(batch["window"], batch["log_scale"])
    ok = batch["ok"]
    cos = (dirs * batch["dirs"]).sum(-1).clamp(-1, 1)
    ang = torch.acos(cos.clamp(-0.999999, 0.999999)).detach()
    conf_t = torch.exp(-(ang**2) / (2 * CONF_SIGMA**2))
    bce = nn.functional.binary_cross_entropy(conf.clamp(1e-5, 1 - 1e-5), conf_t, reduction="none")
    dist = torch.sqrt(((kps - batch["keypoints"]) ** 2).sum(-1) + 1e-12)
    w = ok.float()
    denom = w.sum().clamp(min=1.0)
    return {
        "mpjpe": (dist.mean(-1) * w).sum() / denom,
        "dir": ((1 - cos).mean(-1) * w).sum() / denom,
        "conf": (bce.mean(-1) * w).sum() / denom,
        "angle_deg": (torch.rad2deg(ang).mean(-1) * w).sum() / denom,
    }


class BatchStream(torch.utils.data.IterableDataset):
    """Endless training batches, drawn in a worker process (seeded: one worker, one order):
    ``n`` windows, the last ``n_detected`` of them from ``detected`` (real detections)."""

    def __init__(
        self,
        pieces: Pieces,
        noise: NoiseModel,
        seed: int,
        n: int,
        window: int,
        detected: Detected | None = None,
        n_detected: int = 0,
    ):
        super().__init__()
        self.pieces, self.noise, self.seed, self.n, self.window = pieces, noise, seed, n, window
        self.detected, self.n_detected = detected, n_detected if detected is not None else 0

    def __iter__(self):
        if torch.utils.data.get_worker_info() is not None:
            # A worker is the run's second process: niced, so the run holds one core only.
            os.nice(WORKER_NICE)
        rng = np.random.default_rng([self.seed, 2])
        while True:
            batch = make_batch(self.pieces, self.noise, rng, self.n - self.n_detected, self.window)
            if self.n_detected:
                real = self.detected.batch(rng, self.n_detected, self.window)
                batch = concat_batches(batch, real)
            yield to_torch(batch)


def to_torch(batch: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in batch.items()}


def evaluate(net: Net, batches: list[dict[str, torch.Tensor]]) -> dict[str, float]:
    """Mean losses over fixed batches (no gradients)."""
    net.eval()
    acc: dict[str, float] = {}
    with torch.no_grad():
        for b in batches:
            for k, v in losses(net, b).items():
                acc[k] = acc.get(k, 0.0) + float(v) / len(batches)
    net.train()
    return acc


# ----------------------------------------------------------------------------- export
class Exported(nn.Module):
    def __init__(self, net: Net) -> None:
        super().__init__()
        self.net = net

    def forward(self, window: torch.Tensor, log_scale: torch.Tensor):
        return self.net(window, log_scale)


def export_onnx(net: Net, path: Path, provenance: dict) -> None:
    import onnx

    net.eval()
    t = net.window
    dummy = (torch.zeros(1, t, K, 3), torch.zeros(1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.onnx.export(
        Exported(net),
        dummy,
        str(path),
        input_names=list(INPUTS),
        output_names=list(OUTPUTS),
        dynamic_axes={name: {0: "N"} for name in INPUTS + OUTPUTS},
        opset_version=17,
        dynamo=False,
    )
    proto = onnx.load(str(path))
    for key, value in (("format", FORMAT), ("provenance", json.dumps(provenance, sort_keys=True))):
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(proto, str(path))


def load_init(net: Net, path: Path) -> dict:
    """Set ``net``'s weights from a network this tool exported (``--init``: fine-tuning); the
    architecture must match. Returns that network's provenance."""
    import onnx
    from onnx import numpy_helper

    proto = onnx.load(str(path))
    weights = {
        i.name.removeprefix("net."): torch.from_numpy(numpy_helper.to_array(i).copy())
        for i in proto.graph.initializer
    }
    state = net.state_dict()
    if set(weights) != set(state) or any(weights[k].shape != v.shape for k, v in state.items()):
        raise SystemExit(f"{path}: not a network of --window/--width/--blocks as given")
    net.load_state_dict(weights)
    meta = {p.key: p.value for p in proto.metadata_props}
    return json.loads(meta.get("provenance", "{}"))


def detected_batches(path: Path, window: int, chunk: int = 1024) -> list[dict[str, torch.Tensor]]:
    """Every frame of a packed set of real detections as unchanged windows (evaluation)."""
    det = Detected(path)
    frames = np.arange(det.n)
    return [
        to_torch(det.batch(None, 0, window, centre=frames[i : i + chunk]))
        for i in range(0, det.n, chunk)
    ]


def file_info(path: Path | None) -> str | None:
    """A packed file and the JSON beside it (how it was made), for the provenance."""
    if path is None:
        return None
    info = path.with_suffix(".json")
    extra = json.loads(info.read_text()) if info.is_file() else {}
    return f"{path}: " + json.dumps(extra, sort_keys=True)


def git_commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def data_info(data: Path) -> str:
    """How the training data was made: ``train.json`` of tools/lifter_data.py when present."""
    info = data / "train.json"
    if info.is_file():
        return f"{data}: " + json.dumps(json.loads(info.read_text()), sort_keys=True)
    return f"{data} from python tools/lifter_data.py CMU_DIR --source transfer --shapes 2 --seed 0"


def provenance(args: argparse.Namespace, argv: list[str] | None) -> dict:
    """What the network was trained from and how (stored in the ONNX metadata)."""
    return {
        "training_data": "CMU Graphics Lab Motion Capture Database (mocap.cs.cmu.edu), "
        "posed through monocap's default body model by tools/lifter_data.py",
        "split": "monocap.mocap.split: TRAIN subjects for training, VALIDATION subjects for "
        "choosing the weights; TEST subjects never read",
        "data": data_info(args.data),
        "noise_model": str(args.noise),
        "seed": args.seed,
        "command": "python tools/train_lifter.py "
        + " ".join(argv if argv is not None else sys.argv[1:]),
        "commit": git_commit(),
        "window": args.window,
        "width": args.width,
        "blocks": args.blocks,
        "steps": args.steps,
        "batch": args.batch,
        "ema": args.ema,
        "dir_weight": args.dir_weight,
        "noise": "lifter_samples.NoiseModel (exact 0.2, levels 0.5-2.5, failures on, "
        + ("no swap runs)" if args.no_swap_runs else "swap runs)"),
        "lr": args.lr,
        "detected": file_info(args.detected),
        "detected_fraction": args.detected_fraction if args.detected is not None else 0.0,
        "detected_validation": file_info(args.detected_val),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=Path("build/lifter-data"))
    ap.add_argument("--noise", type=Path, default=Path(__file__).with_name("detector_noise.json"))
    ap.add_argument("--out", type=Path, default=Path("src/monocap/data/lifter.onnx"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--window", type=int, default=9)
    ap.add_argument("--width", type=int, default=512)
    ap.add_argument("--blocks", type=int, default=3)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--steps", type=int, default=60000)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--ema", type=float, default=0.999, help="weight average decay per step")
    ap.add_argument(
        "--no-swap-runs",
        action="store_true",
        help="train without the left/right swap failure modes (border cuts stay)",
    )
    ap.add_argument("--dir-weight", type=float, default=2.0, help="of (1 - cos) in the loss")
    ap.add_argument("--eval-every", type=int, default=500)
    ap.add_argument(
        "--threads", type=int, default=1, help="torch threads (1: fastest on a busy machine)"
    )
    ap.add_argument(
        "--workers",
        type=int,
        default=0,
        help="batch-drawing processes (0: in the training process, one core in all)",
    )
    ap.add_argument("--checkpoint", type=Path, default=None, help="export the best so far here")
    ap.add_argument(
        "--init", type=Path, default=None, help="start from this network's weights (.onnx)"
    )
    ap.add_argument(
        "--last", type=Path, default=None, help="also export the last weights (not the best) here"
    )
    ap.add_argument(
        "--snapshots",
        type=Path,
        default=None,
        help="also export the averaged weights at every evaluation here, as step_NNNNN.onnx",
    )
    ap.add_argument(
        "--detected",
        type=Path,
        default=None,
        help="real detections of TRAIN renders (tools/lifter_detected.py pack) mixed in",
    )
    ap.add_argument(
        "--detected-fraction", type=float, default=0.25, help="of each batch, from --detected"
    )
    ap.add_argument(
        "--detected-val",
        type=Path,
        default=None,
        help="real detections of VALIDATION renders: evaluated and part of the best's score",
    )
    ap.add_argument("--max-minutes", type=float, default=85.0, help="stop early past this")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    train = Pieces(args.data / "train.npz")
    val = Pieces(args.data / "validation.npz")
    noise = NoiseModel(args.noise, swaps=not args.no_swap_runs)
    vrng = np.random.default_rng([args.seed, 1])
    val_noisy = [to_torch(make_batch(val, noise, vrng, 1024, args.window)) for _ in range(4)]
    val_exact = [to_torch(make_batch(val, None, vrng, 1024, args.window)) for _ in range(2)]
    val_det = detected_batches(args.detected_val, args.window) if args.detected_val else None
    net = Net(args.window, args.width, args.blocks)
    init = load_init(net, args.init) if args.init is not None else None
    # An exponential moving average of the weights is what is evaluated and shipped: it is
    # good at any step (a run stopped by --max-minutes still gives a settled network).
    ema = copy.deepcopy(net)  # after --init: the average starts from those weights
    for p in ema.parameters():
        p.requires_grad_(False)
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=args.lr, total_steps=args.steps, pct_start=0.05
    )
    log.info(
        "train %d frames, validation %d; %d parameters",
        train.n,
        val.n,
        sum(p.numel() for p in net.parameters()),
    )
    best, best_state, best_step, best_entry = math.inf, None, 0, None
    t0 = time.time()
    history = []
    stream = iter(
        torch.utils.data.DataLoader(
            BatchStream(
                train,
                noise,
                args.seed,
                args.batch,
                args.window,
                Detected(args.detected) if args.detected is not None else None,
                round(args.detected_fraction * args.batch),
            ),
            batch_size=None,
            num_workers=args.workers,
            prefetch_factor=4 if args.workers else None,
        )
    )
    train_mm = math.nan
    if args.snapshots is not None:
        args.snapshots.mkdir(parents=True, exist_ok=True)
    # Step 0 (with --init only) evaluates the starting network: fine-tuning must beat it.
    for step in range(0 if init is not None else 1, args.steps + 1):
        if step > 0:
            batch = next(stream)
            lo = losses(net, batch)
            total = lo["mpjpe"] + args.dir_weight * lo["dir"] + 0.1 * lo["conf"]
            opt.zero_grad()
            total.backward()
            opt.step()
            sched.step()
            with torch.no_grad():
                for e, p in zip(ema.parameters(), net.parameters(), strict=True):
                    e.lerp_(p, 1.0 - args.ema)
            train_mm = 1000 * float(lo["mpjpe"].detach())
        if step % args.eval_every == 0 or step == args.steps:
            vn, ve = evaluate(ema, val_noisy), evaluate(ema, val_exact)
            score = vn["mpjpe"] + vn["dir"]
            history.append({"step": step, "noisy": vn, "exact": ve})
            if val_det is not None:
                # The real detections count as much as the modelled noise in the choice.
                vd = evaluate(ema, val_det)
                score += vd["mpjpe"] + vd["dir"]
                history[-1]["detected"] = vd
            log.info(
                "step %d (%.1f min): train mpjpe %.1f mm; validation noisy %.1f mm %.1f deg, "
                "exact %.1f mm %.1f deg%s",
                step,
                (time.time() - t0) / 60,
                train_mm,
                1000 * vn["mpjpe"],
                vn["angle_deg"],
                1000 * ve["mpjpe"],
                ve["angle_deg"],
                ""
                if val_det is None
                else f", detected {1000 * vd['mpjpe']:.1f} mm {vd['angle_deg']:.1f} deg",
            )
            if args.snapshots is not None:
                # Every evaluated network, for a choice by fit (the validation renders'
                # scores in fit, not this score, pick what ships: docs/lifter.md).
                snap = args.snapshots / f"step_{step:05d}.onnx"
                export_onnx(ema, snap, {**provenance(args, argv), "step": step})
            if score < best:
                best, best_step = score, step
                best_state = {k: v.clone() for k, v in ema.state_dict().items()}
                best_entry = history[-1]
                if args.checkpoint is not None:
                    # The best network so far, usable before the run ends.
                    export_onnx(ema, args.checkpoint, {**provenance(args, argv), "step": step})
        if (time.time() - t0) / 60 > args.max_minutes:
            log.info("stopping at step %d: past --max-minutes", step)
            break
    if args.last is not None:
        # The end of the schedule, for a choice by fit when the validation score's best is
        # an early step (session 4's run G kept step 1000 of 13,000).
        export_onnx(ema, args.last, {**provenance(args, argv), "step": step})
    if best_state is not None:
        ema.load_state_dict(best_state)
    minutes = (time.time() - t0) / 60
    prov = {
        **provenance(args, argv),
        "steps_run": step,
        "best_step": best_step,
        "minutes": round(minutes, 1),
        "validation": best_entry,
    }
    if init is not None:
        # The chain of fine-tunes stays whole: that network's own "init" and total minutes.
        keys = ("command", "commit", "seed", "steps_run", "best_step", "minutes", "init")
        prov["init"] = {"file": str(args.init), **{k: init.get(k) for k in keys}}
        before = init.get("minutes_total", init.get("minutes")) or 0.0
        prov["minutes_total"] = round(minutes + float(before), 1)
    export_onnx(ema, args.out, prov)
    sidecar = args.out.with_suffix(".json")
    sidecar.write_text(json.dumps({**prov, "history": history}, indent=1) + "\n")
    log.info("wrote %s (%.1f MB) after %.1f min", args.out, args.out.stat().st_size / 1e6, minutes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
