"""The authors' architectures (paper Sec. IV-B, V-A, V-B) with random weights, exported to ONNX
as a timing baseline for the shipped models through the same runtime.

    python -m untangle_train.baseline --out DIR [--time]

Writes to DIR (about 85 MB each; never commit them, the bench script uses the gitignored
runs/baseline_models):
- hulk_resnet34.onnx: ResNet-34 dilated to output stride 8 (layer3 dilation 2, layer4
  dilation 4, no stride in either), a 1x1 conv to 4 heatmap channels, bilinear x8 upsampling to
  the input size. `image` [N, 3, 480, 640] -> `heatmaps` [N, 4, 480, 640].
- loki_resnet34.onnx: the same stride-8 trunk on the 200 x 200 crop (the paper resizes the
  60 x 60 crop to 200 x 200); heads: 1x1 conv + x8 upsampling, and global average pooling + a
  linear layer to the angle. `crop` [N, 3, 200, 200] -> `offset_heatmap` [N, 1, 200, 200],
  `angle` [N, 1]. (The paper's LOKI is a ResNet-18; the issue asks for ResNet-34 for both.)
- spiderman_resnet34.onnx: plain ResNet-34 (output stride 32) on the two images stacked as 6
  channels, global average pooling, a linear layer to one logit. `pair` [N, 6, 480, 640] ->
  `logit` [N, 1].

ResNet-34 is written here in plain torch (BasicBlock, layers [3, 4, 6, 3], BatchNorm, ReLU; no
torchvision), initialised as torchvision does (Kaiming-normal convolutions, BN weight 1, bias 0)
after torch.manual_seed(0) for each model, in eval mode. Export: `export.export_onnx` (opset 17,
dynamo=False, dynamic batch axis N, BatchNorm folded). Printed per model: file size, parameter
count and GFLOPs per sample (`common.count_gflops`). With --time, the median wall time of a few
ONNX Runtime runs (`export.session`, 2 intra-op threads) at HULK batch 1, LOKI batch 4,
SPiDERMan batch 1; an indication only, the official timing is the Rust criterion bench.
"""

import argparse
import sys
from pathlib import Path

import torch
import torch.nn as nn
import torch.nn.functional as F

from .common import FRAME_H, FRAME_W, count_gflops
from .export import export_onnx, time_ort

LAYERS = (3, 4, 6, 3)
WIDTHS = (64, 128, 256, 512)
LOKI_SIZE = 200
SEED = 0


class BasicBlock(nn.Module):
    """Two 3 x 3 conv-BN with an identity (or 1x1 conv-BN projection) skip, ReLU after the sum.
    `dilation` replaces stride in the dilated stages: padding = dilation keeps the size."""

    def __init__(self, cin, cout, stride=1, dilation=1):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride=stride, padding=dilation, dilation=dilation, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=dilation, dilation=dilation, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.downsample = None
        if stride != 1 or cin != cout:
            self.downsample = nn.Sequential(nn.Conv2d(cin, cout, 1, stride=stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x):
        skip = x if self.downsample is None else self.downsample(x)
        y = F.relu(self.bn1(self.conv1(x)))
        return F.relu(self.bn2(self.conv2(y)) + skip)


class ResNet34(nn.Module):
    """ResNet-34 trunk: stem (7 x 7 conv stride 2, BN, ReLU, 3 x 3 max pool stride 2) and four
    stages of BasicBlocks. dilated=False: strides 1, 2, 2, 2 (output stride 32). dilated=True:
    layer3 and layer4 keep stride 1 and use dilation 2 and 4 instead (output stride 8)."""

    def __init__(self, in_channels=3, dilated=False):
        super().__init__()
        self.stem = nn.Sequential(nn.Conv2d(in_channels, 64, 7, stride=2, padding=3, bias=False),
                                  nn.BatchNorm2d(64), nn.ReLU(inplace=True),
                                  nn.MaxPool2d(3, stride=2, padding=1))
        strides = (1, 2, 1, 1) if dilated else (1, 2, 2, 2)
        dilations = (1, 1, 2, 4) if dilated else (1, 1, 1, 1)
        stages, cin = [], 64
        for n, cout, stride, dilation in zip(LAYERS, WIDTHS, strides, dilations):
            blocks = [BasicBlock(cin, cout, stride, dilation)]
            blocks += [BasicBlock(cout, cout, 1, dilation) for _ in range(n - 1)]
            stages.append(nn.Sequential(*blocks))
            cin = cout
        self.layer1, self.layer2, self.layer3, self.layer4 = stages
        self.out_channels = cin
        self.stride = 8 if dilated else 32
        init_weights(self)

    def forward(self, x):
        return self.layer4(self.layer3(self.layer2(self.layer1(self.stem(x)))))


def init_weights(model):
    """torchvision's ResNet initialisation."""
    for m in model.modules():
        if isinstance(m, nn.Conv2d):
            nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
        elif isinstance(m, nn.BatchNorm2d):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)


def upsample8(x):
    return F.interpolate(x, scale_factor=8, mode="bilinear", align_corners=False)


class HulkResNet34(nn.Module):
    """Image [N, 3, H, W] -> 4 heatmap logits [N, 4, H, W] (H, W multiples of 8)."""

    def __init__(self):
        super().__init__()
        self.trunk = ResNet34(3, dilated=True)
        self.head = nn.Conv2d(self.trunk.out_channels, 4, 1)

    def features(self, image):
        return self.trunk(image)

    def forward(self, image):
        return upsample8(self.head(self.trunk(image)))


class LokiResNet34(nn.Module):
    """Crop [N, 3, S, S] -> (offset logits [N, 1, S, S], angle [N, 1]) (S a multiple of 8)."""

    def __init__(self):
        super().__init__()
        self.trunk = ResNet34(3, dilated=True)
        self.heat = nn.Conv2d(self.trunk.out_channels, 1, 1)
        self.angle = nn.Linear(self.trunk.out_channels, 1)

    def features(self, crop):
        return self.trunk(crop)

    def forward(self, crop):
        f = self.trunk(crop)
        return upsample8(self.heat(f)), self.angle(f.mean(dim=(2, 3)))


class SpidermanResNet34(nn.Module):
    """Two images stacked [N, 6, H, W] -> logit [N, 1] that the first is denser."""

    def __init__(self):
        super().__init__()
        self.trunk = ResNet34(6, dilated=False)
        self.fc = nn.Linear(self.trunk.out_channels, 1)

    def features(self, pair):
        return self.trunk(pair)

    def forward(self, pair):
        return self.fc(self.trunk(pair).mean(dim=(2, 3)))


# name -> (class, input name, output names, full-size input [C, H, W], timing batch)
MODELS = {
    "hulk_resnet34": (HulkResNet34, "image", ["heatmaps"], (3, FRAME_H, FRAME_W), 1),
    "loki_resnet34": (LokiResNet34, "crop", ["offset_heatmap", "angle"], (3, LOKI_SIZE, LOKI_SIZE), 4),
    "spiderman_resnet34": (SpidermanResNet34, "pair", ["logit"], (6, FRAME_H, FRAME_W), 1),
}


def build(name):
    """The named model, seeded, in eval mode on the CPU."""
    torch.manual_seed(SEED)
    return MODELS[name][0]().eval()


def parameter_count(model):
    return sum(p.numel() for p in model.parameters())


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description="Export the authors' ResNet-34 architectures with random weights to ONNX.")
    p.add_argument("--out", required=True, help="folder for the .onnx files (not to be committed)")
    p.add_argument("--time", action="store_true", help="time each file in ONNX Runtime, 2 intra-op threads")
    p.add_argument("--runs", type=int, default=5, help="timed runs per model (after 1 warm-up run)")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(2)

    rows = []
    for name, (_, input_name, output_names, shape, batch) in MODELS.items():
        model = build(name)
        example = torch.zeros(1, *shape)
        gflops = count_gflops(model, example)
        path = out / f"{name}.onnx"
        export_onnx(model, example, path, input_name, output_names)
        row = {"name": name, "input": f"{input_name} [N, {', '.join(map(str, shape))}]", "batch": batch,
               "params": parameter_count(model), "gflops": gflops, "mb": path.stat().st_size / 1e6}
        print(f"{path}: {row['mb']:.1f} MB, {row['params']:,} parameters, {gflops:.1f} GFLOPs per sample", flush=True)
        if args.time:
            row["ms"] = time_ort(path, shape, threads=2, batch=batch, warmup=1, runs=args.runs)
            print(f"  ORT 2 threads, batch {batch}: median {row['ms']:.1f} ms over {args.runs} runs", flush=True)
        rows.append(row)

    if args.time:
        print("\n| model | input | batch | params | GFLOPs per sample | file | ORT 2 threads, median |")
        print("|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['name']} | {r['input']} | {r['batch']} | {r['params'] / 1e6:.2f} M | {r['gflops']:.1f} "
                  f"| {r['mb']:.1f} MB | {r['ms']:.0f} ms |")
    return rows


if __name__ == "__main__":
    main()
