#!/usr/bin/python3
"""The PyTorch twin of robotteam's networks, for the side-by-side speed benchmark.

    /usr/bin/python3 scripts/pytorch_twin.py --jsonl demos.jsonl --arch paper --epochs 20 \
        --batch 128 --threads 2 --json out.json

Reads the same interchange JSONL that the store imports, replays every demonstration into
(state, action) pairs the way the trainer does (core/state.h's encoding: per block type and
cell, +1 where the target still needs that type, -1 where one has been placed), holds out
10 % of the structures for validation, and trains the twin of one of the project's networks
with the trainer's loop: shuffled minibatches, Adam, and after every epoch the top-1 on up to
2,000 training pairs and on the validation pairs in inference mode. Then it times a batch-1
forward pass and batch-256 inference. Prints a summary and, with --json, writes the figures.

  --arch paper    conv 32-64, dense 256 over the whole volume, 90 logits; the plain softmax
                  over all actions; Adam 1e-3 (`rtctl train --paper`).
  --arch default  the default search's first candidate: conv 32-32-32, each followed by its
                  channel means over the cells (global context), a per-cell head of 32 units
                  and one logit per block type and cell; the cell-feature input channels; the
                  softmax over valid actions only; Adam 3e-3. Of the 15 cell-feature channels
                  the twin computes level, row, column, "supported" and "open" and leaves the
                  ten sweep fractions at 0: the same shapes and the same arithmetic, which is
                  what a speed comparison needs (its accuracy is not the project's).

Needs Debian's python3-torch (scripts/install-bench-deps.sh); Python's own interpreter from
/usr/bin, where Debian installs torch.
"""
import argparse
import json
import random
import statistics
import sys
import time

try:
    import torch
    import torch.nn as tnn
    import torch.nn.functional as F
except ImportError:
    sys.stderr.write("pytorch_twin: PyTorch is not installed; run scripts/install-bench-deps.sh "
                     "(Debian's python3-torch)\n")
    sys.exit(3)

LEVELS, ROWS, COLS = 3, 3, 5
CELLS = LEVELS * ROWS * COLS
TYPES = {"CUBE": 0, "CYLINDER": 1}
CHARS = {"x": 0, "o": 1}
ACTIONS = len(TYPES) * CELLS
CELL_FEATURES = 15


def cell_index(level, row, col):
    return (level * ROWS + row) * COLS + col


def parse_grid(text, line_no):
    target = [-1] * CELLS
    for level, level_text in enumerate(text.split("|")):
        for row, row_text in enumerate(level_text.split("/")):
            for col, ch in enumerate(row_text):
                if ch in CHARS:
                    target[cell_index(level, row, col)] = CHARS[ch]
                elif ch != ".":
                    raise ValueError(f"line {line_no}: grid: unknown character {ch!r}")
    return target


def encode(target, built, features):
    """One state's input channels, [channels][cells], as a flat list."""
    x = [0.0] * ((len(TYPES) + (CELL_FEATURES if features else 0)) * CELLS)
    for cell in range(CELLS):
        if built[cell] >= 0:
            x[built[cell] * CELLS + cell] = -1.0
        elif target[cell] >= 0:
            x[target[cell] * CELLS + cell] = 1.0
    if features:
        base = len(TYPES) * CELLS
        for cell in range(CELLS):
            level, rest = divmod(cell, ROWS * COLS)
            row, col = divmod(rest, COLS)
            supported = level == 0 or built[cell - ROWS * COLS] >= 0
            x[base + cell] = level / (LEVELS - 1)
            x[base + CELLS + cell] = row / (ROWS - 1)
            x[base + 2 * CELLS + cell] = col / (COLS - 1)
            x[base + 3 * CELLS + cell] = 1.0 if supported else 0.0
            x[base + 4 * CELLS + cell] = (
                1.0 if supported and built[cell] < 0 and target[cell] >= 0 else 0.0)
    return x


def valid_mask(target, built):
    mask = [False] * ACTIONS
    for cell in range(CELLS):
        supported = cell < ROWS * COLS or built[cell - ROWS * COLS] >= 0
        if target[cell] >= 0 and built[cell] < 0 and supported:
            mask[target[cell] * CELLS + cell] = True
    return mask


def load_pairs(path, features):
    """{structure: [(input, action, mask), ...]} in file order."""
    groups = {}
    with open(path) as f:
        for line_no, line in enumerate(f, 1):
            if not line.strip():
                continue
            d = json.loads(line)
            target = parse_grid(d["grid"], line_no)
            built = [-1] * CELLS
            pairs = groups.setdefault(d.get("structure_id") or d["grid"], [])
            for step, a in enumerate(d["actions"], 1):
                cell = cell_index(a["level"], a["row"], a["col"])
                block = TYPES[a["block"]]
                pairs.append((encode(target, built, features), block * CELLS + cell,
                              valid_mask(target, built)))
                built[cell] = block
    return groups


class PaperNet(tnn.Module):
    def __init__(self, in_channels):
        super().__init__()
        self.conv0 = tnn.Conv3d(in_channels, 32, 3, padding=1)
        self.conv1 = tnn.Conv3d(32, 64, 3, padding=1)
        self.dense = tnn.Linear(64 * CELLS, 256)
        self.logits = tnn.Linear(256, ACTIONS)

    def forward(self, x):
        x = F.relu(self.conv0(x))
        x = F.relu(self.conv1(x))
        x = F.relu(self.dense(torch.flatten(x, 1)))
        return self.logits(x)


class PerCellNet(tnn.Module):
    """Convolutions with global context, then 1x1x1 layers per cell."""

    def __init__(self, in_channels, conv=(32, 32, 32), hidden=32):
        super().__init__()
        self.convs = tnn.ModuleList()
        c = in_channels
        for out in conv:
            self.convs.append(tnn.Conv3d(c, out, 3, padding=1))
            c = 2 * out
        self.hidden = tnn.Conv3d(c, hidden, 1)
        self.logits = tnn.Conv3d(hidden, len(TYPES), 1)

    def forward(self, x):
        for conv in self.convs:
            x = F.relu(conv(x))
            x = torch.cat([x, x.mean(dim=(2, 3, 4), keepdim=True).expand_as(x)], dim=1)
        x = F.relu(self.hidden(x))
        return torch.flatten(self.logits(x), 1)  # [type][cell], as action ids


def top1(model, x, y, masks, batch=1024):
    model.eval()
    right = 0
    with torch.no_grad():
        for i in range(0, len(y), batch):
            logits = model(x[i:i + batch]).masked_fill(~masks[i:i + batch], float("-inf"))
            right += int((logits.argmax(1) == y[i:i + batch]).sum())
    model.train()
    return right / max(1, len(y))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--jsonl", required=True)
    p.add_argument("--arch", choices=["paper", "default"], default="paper")
    p.add_argument("--epochs", type=int, default=20)
    p.add_argument("--batch", type=int, default=128)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--validation-fraction", type=float, default=0.1)
    p.add_argument("--forwards", type=int, default=2000, help="batch-1 forward passes timed")
    p.add_argument("--json", help="write the figures here")
    args = p.parse_args()

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rng = random.Random(args.seed)
    features = args.arch == "default"
    groups = load_pairs(args.jsonl, features)
    names = sorted(groups)
    rng.shuffle(names)
    held = max(1, round(len(names) * args.validation_fraction)) if args.validation_fraction else 0
    val_names, train_names = names[:held], names[held:]

    def tensors(keys):
        pairs = [pair for k in keys for pair in groups[k]]
        channels = len(pairs[0][0]) // CELLS
        x = torch.tensor([q[0] for q in pairs]).reshape(len(pairs), channels, LEVELS, ROWS, COLS)
        return x, torch.tensor([q[1] for q in pairs]), torch.tensor([q[2] for q in pairs])

    x_train, y_train, m_train = tensors(train_names)
    x_val, y_val, m_val = tensors(val_names) if val_names else (x_train[:0], y_train[:0],
                                                                 m_train[:0])
    channels = x_train.shape[1]
    if args.arch == "paper":
        model, lr, masked = PaperNet(channels), 1e-3, False
    else:
        model, lr, masked = PerCellNet(channels), 3e-3, True
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    n = len(y_train)
    print(f"pytorch {torch.__version__}, {args.threads} threads, {args.arch} network, "
          f"{sum(t.numel() for t in model.parameters())} parameters; {n} training pairs, "
          f"{len(y_val)} validation pairs", flush=True)

    start = time.perf_counter()
    for epoch in range(1, args.epochs + 1):
        order = torch.randperm(n)
        total = 0.0
        for i in range(0, n, args.batch):
            idx = order[i:i + args.batch]
            logits = model(x_train[idx])
            if masked:
                logits = logits.masked_fill(~m_train[idx], float("-inf"))
            loss = F.cross_entropy(logits, y_train[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss) * len(idx)
        sample = order[:2000]
        train_acc = top1(model, x_train[sample], y_train[sample], m_train[sample])
        val_acc = top1(model, x_val, y_val, m_val)
        print(f"epoch {epoch}: loss {total / n:.4f}, train top-1 {100 * train_acc:.1f} %, "
              f"validation top-1 {100 * val_acc:.1f} %", flush=True)
    train_seconds = time.perf_counter() - start

    model.eval()
    one = x_train[:1].clone()
    latencies = []
    with torch.no_grad():
        for _ in range(200):
            model(one)
        for _ in range(args.forwards):
            t0 = time.perf_counter()
            model(one)
            latencies.append(time.perf_counter() - t0)
        big = x_train[:256].clone()
        rates = []
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(20):
                model(big)
            rates.append(20 * 256 / (time.perf_counter() - t0))
    latencies.sort()
    figures = {
        "arch": args.arch,
        "train_pairs": n,
        "validation_pairs": len(y_val),
        "epochs": args.epochs,
        "train_seconds": train_seconds,
        "samples_per_second": n * args.epochs / train_seconds,
        "validation_top1": val_acc,
        "forward1_p50_us": 1e6 * latencies[len(latencies) // 2],
        "forward1_p99_us": 1e6 * latencies[int(len(latencies) * 0.99)],
        "batch256_states_per_second": statistics.median(rates),
    }
    print(json.dumps(figures, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(figures, f)


if __name__ == "__main__":
    main()
