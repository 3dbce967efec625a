"""Training throughput of the smoke recipe's network (or any setup): a table of ms per step.

Times forward + backward + optimiser step on random inputs (no data loading)
and the inference forward, after warm-up, median of the timed steps. Use it
to check that the smoke recipe (``edge.training.smoke.SMOKE_RECIPE``) fits
its ~3 minute budget on a given CPU: epochs x steps x ms/step.

    python tools/bench_train.py                       # the smoke network, 2 threads
    python tools/bench_train.py --setups A,E --height 320 --width 480 --batch 2 --iters 3
"""

from __future__ import annotations

import argparse

import torch
import torch.nn.functional as F

from edge.models import build_model
from edge.timing import median_ms
from edge.training.smoke import SMOKE_RECIPE


def _bench(setup: str, args: argparse.Namespace, tiny: dict) -> tuple[float, float]:
    """(train ms per step, eval ms per frame) of one setup."""
    torch.manual_seed(0)
    model = build_model(setup, input_height=args.height, input_width=args.width, **tiny)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    rgb = torch.randn(args.batch, 3, args.height, args.width)
    second = torch.randn(args.batch, model.config.second_channels, args.height, args.width)
    label = torch.randint(0, model.config.num_classes, (args.batch, args.height, args.width))

    def step() -> None:
        loss = F.cross_entropy(model(rgb, second), label)
        opt.zero_grad()
        loss.backward()
        opt.step()

    model.train()
    train_ms = median_ms(step, args.iters, args.warmup)
    model.eval()
    with torch.inference_mode():
        eval_ms = median_ms(lambda: model(rgb[:1], second[:1]), args.iters, args.warmup)
    return train_ms, eval_ms


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--setups", default=SMOKE_RECIPE.setup)
    p.add_argument("--height", type=int, default=SMOKE_RECIPE.model["input_height"])
    p.add_argument("--width", type=int, default=SMOKE_RECIPE.model["input_width"])
    p.add_argument("--batch", type=int, default=SMOKE_RECIPE.train["batch_size"])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--iters", type=int, default=8)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    tiny = {k: v for k, v in SMOKE_RECIPE.model.items()
            if k not in ("input_height", "input_width")}
    epochs = SMOKE_RECIPE.train["epochs"]
    steps = SMOKE_RECIPE.train_frames // SMOKE_RECIPE.train["batch_size"]
    print("| setup | input | batch | train ms/step | eval ms/frame | smoke epochs x steps "
          "| est. train s |")
    print("|---|---|---|---|---|---|---|")
    for setup in [s.strip() for s in args.setups.split(",") if s.strip()]:
        train_ms, eval_ms = _bench(setup, args, tiny)
        print(f"| {setup} | {args.height}x{args.width} | {args.batch} | {train_ms:.0f} | "
              f"{eval_ms:.0f} | {epochs} x {steps} | {epochs * steps * train_ms / 1e3:.0f} |")

if __name__ == "__main__":
    main()
