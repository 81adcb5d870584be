"""The Python reference for bench_train: the same policy network as policy/model.cc, written with
PyTorch (Debian's python3-torch), trained on the same random batch with the same optimiser.
Prints one JSON line: steps per second, parameter count, peak resident memory.

Usage: /usr/bin/python3 bench/train_reference.py CONFIG_JSON STEPS THREADS VOCAB
"""
import json
import math
import resource
import sys
import time

import torch
import torch.nn as nn
import torch.nn.functional as F


class Mlp(nn.Module):
    def __init__(self, d, hidden):
        super().__init__()
        self.fc1, self.fc2 = nn.Linear(d, hidden), nn.Linear(hidden, d)

    def forward(self, x):
        return self.fc2(F.gelu(self.fc1(x)))


class VitAttention(nn.Module):
    def __init__(self, d, heads):
        super().__init__()
        self.heads, self.qkv, self.proj = heads, nn.Linear(d, 3 * d), nn.Linear(d, d)

    def forward(self, x):
        b, t, d = x.shape
        q, k, v = self.qkv(x).view(b, t, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        att = torch.softmax(q @ k.transpose(-2, -1) / math.sqrt(d // self.heads), -1)
        return self.proj((att @ v).transpose(1, 2).reshape(b, t, d))


class VitBlock(nn.Module):
    def __init__(self, d, heads, hidden):
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(d), nn.LayerNorm(d)
        self.attn, self.mlp = VitAttention(d, heads), Mlp(d, hidden)

    def forward(self, x):
        x = x + self.attn(self.norm1(x))
        return x + self.mlp(self.norm2(x))


class RmsNorm(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(d))

    def forward(self, x):
        return x * torch.rsqrt(x.pow(2).mean(-1, keepdim=True) + 1e-6) * self.weight


def rotate_half(x):
    h = x.shape[-1] // 2
    return torch.cat([-x[..., h:], x[..., :h]], -1)


class LlamaAttention(nn.Module):
    def __init__(self, d, heads):
        super().__init__()
        self.heads = heads
        self.q_proj, self.k_proj, self.v_proj, self.o_proj = (nn.Linear(d, d, bias=False) for _ in range(4))

    def forward(self, x, cos, sin, mask):
        b, t, d = x.shape
        split = lambda y: y.view(b, t, self.heads, d // self.heads).transpose(1, 2)
        q, k, v = split(self.q_proj(x)), split(self.k_proj(x)), split(self.v_proj(x))
        q, k = q * cos + rotate_half(q) * sin, k * cos + rotate_half(k) * sin
        s = q @ k.transpose(-2, -1) / math.sqrt(d // self.heads) + mask
        return self.o_proj((torch.softmax(s, -1) @ v).transpose(1, 2).reshape(b, t, d))


class DecoderLayer(nn.Module):
    def __init__(self, d, heads, hidden):
        super().__init__()
        self.input_layernorm, self.post_attention_layernorm = RmsNorm(d), RmsNorm(d)
        self.self_attn = LlamaAttention(d, heads)
        self.gate_proj, self.up_proj = nn.Linear(d, hidden, bias=False), nn.Linear(d, hidden, bias=False)
        self.down_proj = nn.Linear(hidden, d, bias=False)

    def forward(self, x, cos, sin, mask):
        x = x + self.self_attn(self.input_layernorm(x), cos, sin, mask)
        y = self.post_attention_layernorm(x)
        return x + self.down_proj(F.silu(self.gate_proj(y)) * self.up_proj(y))


class VlaModel(nn.Module):
    def __init__(self, c, vocab, pad):
        super().__init__()
        self.c, self.pad = c, pad
        patches = (c["image_size"] // c["patch_size"]) ** 2
        n, channels = c["vision_stem"], 3
        self.stem = nn.ModuleList()
        for i in range(n):
            self.stem.append(nn.Conv2d(channels, c["vision_width"] >> (n - 1 - i), 3, stride=2, padding=1))
            channels = c["vision_width"] >> (n - 1 - i)
        span = c["patch_size"] >> n
        self.patch_embed = nn.Conv2d(channels, c["vision_width"], span, stride=span)
        self.pos_embed = nn.Parameter(torch.randn(1, patches, c["vision_width"]) * 0.02)
        self.blocks = nn.ModuleList(VitBlock(c["vision_width"], c["vision_heads"], c["vision_mlp"])
                                    for _ in range(c["vision_depth"]))
        self.vnorm = nn.LayerNorm(c["vision_width"])
        dims = [c["vision_width"]] + [c["projector_hidden"]] * (c["projector_layers"] - 1) + [c["width"]]
        self.projector = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims, dims[1:]))
        self.embed_tokens = nn.Embedding(vocab, c["width"])
        nn.init.normal_(self.embed_tokens.weight, 0, 0.02)
        self.layers = nn.ModuleList(DecoderLayer(c["width"], c["heads"], c["mlp_hidden"]) for _ in range(c["depth"]))
        self.norm = RmsNorm(c["width"])
        self.lm_head = nn.Linear(c["width"], vocab, bias=False)
        self.proprio = nn.Linear(c["proprio_dim"], c["width"]) if c["proprio_dim"] > 0 else None

    def forward(self, images, instruction, actions, state):
        x = images
        for conv in self.stem:
            x = F.gelu(conv(x))
        x = self.patch_embed(x).flatten(2).transpose(1, 2) + self.pos_embed
        for blk in self.blocks:
            x = blk(x)
        x = self.vnorm(x)
        for i, fc in enumerate(self.projector):
            x = fc(x) if i == 0 else fc(F.gelu(x))
        if self.proprio is not None:
            x = torch.cat([x, self.proprio(state).unsqueeze(1)], 1)
        b, p, l, a = x.shape[0], x.shape[1], instruction.shape[1], actions.shape[1]
        tokens = torch.cat([instruction, actions[:, :a - 1]], 1)
        h = torch.cat([x, self.embed_tokens(tokens)], 1)
        keep = torch.cat([torch.ones(b, p, dtype=torch.bool), instruction != self.pad,
                          torch.ones(b, a - 1, dtype=torch.bool)], 1)
        t, hd = h.shape[1], self.c["width"] // self.c["heads"]
        inv = (self.c["rope_theta"] ** (-torch.arange(0, hd, 2, dtype=torch.float64) / hd)).float()
        freqs = torch.outer(torch.arange(t, dtype=torch.float32), inv)
        emb = torch.cat([freqs, freqs], -1)
        allowed = torch.ones(t, t, dtype=torch.bool).tril()[None, None] & keep[:, None, None, :]
        mask = torch.zeros(allowed.shape).masked_fill(~allowed, -1e9)
        for layer in self.layers:
            h = layer(h, emb.cos(), emb.sin(), mask)
        return self.lm_head(self.norm(h[:, p + l - 1:p + l - 1 + a]))


def main():
    c = json.loads(sys.argv[1])
    if c.get("vision_encoder", "vit") != "vit" or c.get("action_decoding", "autoregressive") != "autoregressive":
        sys.exit("train_reference.py rewrites the ViT, autoregressive network only (configs/models/vit_small.yaml)")
    steps, threads, vocab = int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    torch.set_num_threads(threads)
    torch.manual_seed(c["seed"])
    model = VlaModel(c, vocab, 3)
    opt = torch.optim.AdamW(model.parameters(), lr=c["lr"], weight_decay=c["weight_decay"])
    b, s = c["batch_size"], c["image_size"]
    images = torch.randn(b, 3, s, s)
    instruction = torch.randint(4, vocab - c["action_bins"], (b, c["max_instruction_tokens"]))
    actions = torch.randint(vocab - c["action_bins"], vocab, (b, c["action_dim"]))
    state = torch.rand(b, c["proprio_dim"]) * 2 - 1

    def step():
        opt.zero_grad()
        loss = F.cross_entropy(model(images, instruction, actions, state).reshape(-1, vocab), actions.reshape(-1))
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), c["clip"])
        opt.step()
        return loss.item()

    for _ in range(3):
        step()
    start = time.perf_counter()
    for _ in range(steps):
        last = step()
    seconds = time.perf_counter() - start
    print(json.dumps({"steps_per_second": steps / seconds, "params": sum(p.numel() for p in model.parameters()),
                      "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "loss": last,
                      "torch": torch.__version__}))


if __name__ == "__main__":
    main()
