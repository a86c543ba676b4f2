"""Trains the shipped depth model: a small U-Net-like encoder–decoder in the spirit of SPEC §3 (skip
connections, DenseDepth's target encoding and loss), on the simulated depth set, exported to ONNX.

    python -m fastobstacle.train.depth --data DIR [DIR ...] --out python/fastobstacle/models/depth_default.onnx

Each DIR holds simulated RGB PNGs and uint16 millimetre depth PNGs (``fastobstacle sim depth`` for random
views, ``fastobstacle sim approach`` for views down the flight path), or is a folder of such data sets (shards
written by separate runs, e.g. ``sets/shard-0``, ``sets/shard-1`` from ``sim depth --seed S --out sets/shard-S``
on several nodes): all are read in place as one set (:func:`fastobstacle.io.depth_files.find_rgbd_set`; sets
of different image sizes are refused). Beside the ONNX file the PyTorch weights
are saved as ``.pt``; ``--init`` starts from such a file (fine-tuning instead of training from scratch).

What differs from the reference, and why: the encoder is a few depthwise-separable stages trained from
scratch instead of an ImageNet DenseNet169 (no weights can be downloaded here, and the whole frame must run at
≥ 30 fps on two CPU cores); Adam at 1e-3 with cosine decay instead of 1e-4 for 40 epochs (minutes of CPU, not
53 GPU hours). Target encoding and augmentation are the reference's, and so is the loss by default;
``--l1-weight`` raises its depth term (the shipped model's last stage used 1.0: docs/MODEL_CARD_depth.md).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time
from pathlib import Path

import numpy as np

from fastobstacle._extras import require
from fastobstacle._validate import parse_size
from fastobstacle._onnx import write_contract
from fastobstacle.io.depth_files import find_rgbd_set
from fastobstacle.train.contracts import depth_contract
from fastobstacle.train.provenance import provenance

log = logging.getLogger(__name__)

#: (height, width) the network takes by default (``--input-size``); its output is half that, like DenseDepth's.
INPUT_SIZE = (192, 256)
MIN_DEPTH_CM, MAX_DEPTH_CM = 10.0, 1000.0


def _torch():
    return require("torch", "training", extra="train")


def build_model(width: int = 16):
    """The network: encoder at 1/2 … 1/32 with depthwise-separable stages, decoder with bilinear ×2
    upsampling and skip connections, LeakyReLU(0.2) as in the reference's decoder, output at 1/2."""
    torch = _torch()
    from torch import nn  # a module, so that mypy takes nn.Module as a type (torch is loaded: _torch())

    def sep(cin, cout, stride=1):
        return nn.Sequential(
            nn.Conv2d(cin, cin, 3, stride, 1, groups=cin, bias=False), nn.BatchNorm2d(cin), nn.ReLU(inplace=True),
            nn.Conv2d(cin, cout, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))

    class Up(nn.Module):
        def __init__(self, cin, cskip, cout):
            super().__init__()
            self.conv = nn.Sequential(nn.Conv2d(cin + cskip, cout, 3, 1, 1), nn.LeakyReLU(0.2, inplace=True),
                                      nn.Conv2d(cout, cout, 3, 1, 1, groups=cout), nn.Conv2d(cout, cout, 1),
                                      nn.LeakyReLU(0.2, inplace=True))

        def forward(self, x, skip):
            x = nn.functional.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            return self.conv(torch.cat([x, skip], 1))

    class TinyDepthNet(nn.Module):
        def __init__(self, w):
            super().__init__()
            self.stem = nn.Sequential(nn.Conv2d(3, w, 3, 2, 1, bias=False), nn.BatchNorm2d(w), nn.ReLU(inplace=True))  # 1/2
            self.e2 = sep(w, 2 * w, 2)       # 1/4
            self.e3 = sep(2 * w, 4 * w, 2)   # 1/8
            self.e4 = sep(4 * w, 6 * w, 2)   # 1/16
            self.e5 = nn.Sequential(sep(6 * w, 8 * w, 2), sep(8 * w, 8 * w))  # 1/32, wide context
            self.d4 = Up(8 * w, 6 * w, 6 * w)
            self.d3 = Up(6 * w, 4 * w, 4 * w)
            self.d2 = Up(4 * w, 2 * w, 2 * w)
            self.d1 = Up(2 * w, w, w)
            self.head = nn.Conv2d(w, 1, 3, 1, 1)

        def forward(self, x):
            s1 = self.stem(x)
            s2 = self.e2(s1)
            s3 = self.e3(s2)
            s4 = self.e4(s3)
            s5 = self.e5(s4)
            y = self.d4(s5, s4)
            y = self.d3(y, s3)
            y = self.d2(y, s2)
            y = self.d1(y, s1)
            # DenseDepth's target 1000 / depth_cm lies in [1, 100]; softplus keeps the output positive.
            return nn.functional.softplus(self.head(y)) + 0.5

    return TinyDepthNet(width)


def to_target(depth_m: np.ndarray) -> np.ndarray:
    """DenseDepth's encoding: 1000 / depth_cm, depth clipped to [10 cm, 10 m]."""
    cm = np.clip(depth_m * 100.0, MIN_DEPTH_CM, MAX_DEPTH_CM)
    return (1000.0 / cm).astype(np.float32)


def load_pairs(pairs: list[tuple[Path, Path]], input_size: tuple[int, int] = INPUT_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """RGB uint8 (N, H, W, 3) at ``input_size`` and depth metres (N, H/2, W/2)."""
    import cv2

    h, w = input_size
    rgbs, depths = [], []
    for rp, dp in pairs:
        bgr = cv2.imread(str(rp), cv2.IMREAD_COLOR)
        d = cv2.imread(str(dp), cv2.IMREAD_UNCHANGED)
        if bgr is None or d is None or d.dtype != np.uint16:
            raise SystemExit(f"unreadable pair {rp} / {dp}")
        rgbs.append(cv2.resize(bgr, (w, h), interpolation=cv2.INTER_AREA)[..., ::-1])
        dm = d.astype(np.float32) / 1000.0
        dm[d == 0] = np.nan  # 0 = no depth
        depths.append(cv2.resize(dm, (w // 2, h // 2), interpolation=cv2.INTER_NEAREST))
    return np.stack(rgbs), np.stack(depths)


def densedepth_loss(pred, target, valid, l1_weight: float = 0.1):
    """1.0 · clip((1 − SSIM) / 2, 0, 1) + 1.0 · mean|∇ŷ − ∇y| + ``l1_weight`` · mean|ŷ − y| (SPEC §3: 0.1), SSIM
    with max_val 100 over 7×7 windows; invalid pixels take the prediction's value so they add no error."""
    torch = _torch()
    f = torch.nn.functional
    target = torch.where(valid, target, pred.detach())
    l1 = (pred - target).abs().mean()
    gx = lambda t: t[..., :, 1:] - t[..., :, :-1]  # noqa: E731
    gy = lambda t: t[..., 1:, :] - t[..., :-1, :]  # noqa: E731
    edges = (gx(pred) - gx(target)).abs().mean() + (gy(pred) - gy(target)).abs().mean()
    c1, c2 = (0.01 * 100) ** 2, (0.03 * 100) ** 2
    mu_p, mu_t = f.avg_pool2d(pred, 7, 1, 3), f.avg_pool2d(target, 7, 1, 3)
    var_p = f.avg_pool2d(pred * pred, 7, 1, 3) - mu_p**2
    var_t = f.avg_pool2d(target * target, 7, 1, 3) - mu_t**2
    cov = f.avg_pool2d(pred * target, 7, 1, 3) - mu_p * mu_t
    ssim = ((2 * mu_p * mu_t + c1) * (2 * cov + c2)) / ((mu_p**2 + mu_t**2 + c1) * (var_p + var_t + c2))
    l_ssim = torch.clamp((1 - ssim.mean()) / 2, 0, 1)
    return l_ssim + edges + l1_weight * l1


def train(data: Path | list[Path], out: Path, *, epochs: int = 20, batch: int = 16, lr: float = 1e-3, seed: int = 0,
          width: int = 16, val_fraction: float = 0.1, threads: int | None = None, checkpoint: bool = False,
          init: Path | None = None, input_size: tuple[int, int] = INPUT_SIZE, l1_weight: float = 0.1) -> dict:
    folders = [Path(data)] if isinstance(data, (str, Path)) else [Path(d) for d in data]
    # One set of every folder's pairs, read in place: shards of many workers too (before torch: bad data fails fast).
    rgbd = find_rgbd_set(folders)
    pairs = list(rgbd.pairs)
    if not pairs:
        raise SystemExit(f"no rgb/depth PNG pairs under {', '.join(str(d) for d in folders)}")
    log.info("%d pairs in %d data set(s)", len(pairs), len(rgbd.sets))
    torch = _torch()
    from tqdm import tqdm

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    if threads:
        torch.set_num_threads(threads)
    t_start = time.time()
    input_size = (int(input_size[0]), int(input_size[1]))
    if min(input_size) < 32:
        raise SystemExit(f"input_size: the encoder needs at least 32×32, got {input_size}")
    # provenance: the command (as its arguments), data sets by their generator's record, no local paths
    argv = ["--data", *map(str, folders), "--out", str(out), "--epochs", str(epochs), "--batch", str(batch),
            "--lr", str(lr), "--seed", str(seed), "--width", str(width), "--input-size", f"{input_size[1]}x{input_size[0]}",
            "--l1-weight", str(l1_weight)]
    argv += (["--threads", str(threads)] if threads else []) + (["--checkpoint"] if checkpoint else [])
    argv += ["--init", Path(init).name] if init is not None else []
    record = provenance("fastobstacle.train.depth", argv, data=folders, out=out)
    rgb, depth = load_pairs(pairs, input_size)
    order = rng.permutation(len(rgb))
    n_val = max(1, int(len(rgb) * val_fraction))
    train_idx = order[n_val:]   # the first n_val are held out
    x_all = torch.from_numpy(rgb).permute(0, 3, 1, 2).contiguous()  # uint8, converted per batch
    y_all = torch.from_numpy(np.where(np.isfinite(depth), to_target(np.nan_to_num(depth, nan=1.0)), np.nan))[:, None]

    model = build_model(width)
    if init is not None:
        model.load_state_dict(torch.load(init, map_location="cpu"))
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    steps = epochs * math.ceil(len(train_idx) / batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.1)
    history = []
    for epoch in range(epochs):
        model.train()
        perm = rng.permutation(train_idx)
        total = 0.0
        bar = tqdm(range(0, len(perm), batch), desc=f"epoch {epoch + 1}/{epochs}", unit="batch", leave=False)
        for s in bar:
            idx = torch.from_numpy(perm[s : s + batch])
            x = x_all[idx].float() / 255.0
            y = y_all[idx]
            # The reference's augmentation: horizontal flip and colour-channel permutation, each p = 0.5.
            if rng.random() < 0.5:
                x, y = x.flip(-1), y.flip(-1)
            if rng.random() < 0.5:
                x = x[:, torch.from_numpy(rng.permutation(3))]
            valid = torch.isfinite(y)
            pred = model(x)
            loss = densedepth_loss(pred, torch.nan_to_num(y, nan=1.0), valid, l1_weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss) * len(idx)
            bar.set_postfix(loss=f"{float(loss):.4f}")
        history.append(total / len(train_idx))
        log.info("epoch %d: loss %.4f", epoch + 1, history[-1])
        print(f"epoch {epoch + 1}/{epochs}: train loss {history[-1]:.4f}")
        if checkpoint:
            # A usable model after every epoch: long CPU runs can be stopped and still leave one.
            _save(model, out, record, pairs, train_idx, n_val, epoch + 1, batch, lr, seed, width, time.time() - t_start,
                  history, init, input_size, l1_weight)
            model.train()
    return _save(model, out, record, pairs, train_idx, n_val, epochs, batch, lr, seed, width, time.time() - t_start,
                 history, init, input_size, l1_weight)


def _save(model, out: Path, data, pairs, train_idx, n_val, epochs, batch, lr, seed, width, wall, history, init=None,
          input_size=INPUT_SIZE, l1_weight=0.1) -> dict:
    model.eval()
    out.parent.mkdir(parents=True, exist_ok=True)
    export_onnx(model, out, input_size)
    _torch().save(model.state_dict(), out.with_suffix(".pt"))
    train = {**data, "init": None if init is None else Path(init).name, "l1_weight": l1_weight,
             "width": width, "parameters": int(sum(p.numel() for p in model.parameters())), "pairs": len(pairs),
             "train": int(len(train_idx)), "val": int(n_val), "epochs": epochs, "batch": batch, "lr": lr,
             "seed": seed, "wall_s": round(wall, 1), "loss": [round(v, 5) for v in history]}
    contract = depth_contract(input_size=input_size, train=train)
    write_contract(out, contract)  # the preprocessing and encoding travel in the model (fastobstacle._onnx)
    return {"contract": contract, "train": train}


def export_onnx(model, out: Path, input_size: tuple[int, int] = INPUT_SIZE) -> None:
    torch = _torch()
    h, w = input_size
    dummy = torch.zeros(1, 3, h, w)
    kwargs = dict(input_names=["image"], output_names=["depth"], opset_version=17)
    try:
        torch.onnx.export(model, (dummy,), str(out), dynamo=False, **kwargs)
    except TypeError:  # older torch without the dynamo switch
        torch.onnx.export(model, (dummy,), str(out), **kwargs)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fastobstacle.train.depth", description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, nargs="+", required=True, help="folders of RGB + depth PNG pairs, or folders of such data sets (shards)")
    ap.add_argument("--input-size", type=parse_size, metavar="WxH", default=(INPUT_SIZE[1], INPUT_SIZE[0]),
                    help=f"network input, width x height (default: {INPUT_SIZE[1]}x{INPUT_SIZE[0]})")
    ap.add_argument("--l1-weight", type=float, default=0.1,
                    help="weight of the depth term of the loss (default: the reference's %(default)s)")
    ap.add_argument("--init", type=Path, default=None, help="start from these PyTorch weights (.pt)")
    ap.add_argument("--out", type=Path, default=Path("python/fastobstacle/models/depth_default.onnx"))
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--width", type=int, default=16)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--checkpoint", action="store_true", help="export the model after every epoch")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    meta = train(args.data, args.out, epochs=args.epochs, batch=args.batch, lr=args.lr, seed=args.seed,
                 width=args.width, threads=args.threads, checkpoint=args.checkpoint, init=args.init,
                 input_size=(args.input_size[1], args.input_size[0]), l1_weight=args.l1_weight)
    print(json.dumps(meta["train"], indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
