"""A tabletop policy written in plain PyTorch, unlike vlaforget's built-in one on purpose.

vlaforget's base is a FiLM CNN feeding one keypoint token to a Llama-style decoder over 256-bin
action tokens, trained with cross-entropy. This one is what a PyTorch user might bring instead:
- a residual CNN with batch norm, the instruction tiled and concatenated as extra input
  channels of its blocks (no FiLM: nothing scales or shifts the image features);
- the instruction tokenized by the module itself from raw strings (a word vocabulary);
- the instruction attends over the image's 16 x 16 feature grid (multi-head cross-attention,
  two rounds), and where each head looks (its attention-weighted position) is a feature, as
  are the feature channels' spatial-softmax keypoints;
- continuous 7-D actions in chunks of CHUNK steps, regressed with an L1 loss as ACT does.

Names follow Hugging Face's LLaVA layout (vision_tower / multi_modal_projector / language_model)
so vlaforget's default stage map finds VLA-Forget's three stages without an adapter entry.

The exported methods (docs/byo-policy.md):
  loss(batch, instruction) -> [B]      per-example L1 on the normalised action chunk
  act(obs, instruction) -> [B, CHUNK, 7] the next CHUNK actions, in the dataset's units
  features(batch, instruction) -> [B, D] the fused representation the action head reads
batch / obs: "image" uint8 [B, 96, 96, 3] RGB, "state" float [B, 7] (and "action" float
[B, CHUNK, 7] in a batch); instruction: List[str], one per example.
"""
from typing import Dict, List

import torch
import torch.nn as nn
import torch.nn.functional as F

IMAGE = 96    # what the store holds and the simulator renders
INPUT = 64    # what the encoder sees (area-resized inside the module)
GRID = 16     # the encoder's output grid
MAX_WORDS = 12
KEYPOINTS = 64  # the vision tower's channels, each a spatial-softmax keypoint


class ResBlock(nn.Module):
    """A residual block whose first convolution also reads `cond` channels: the instruction,
    tiled over the image and concatenated (conditioning by concatenation, not FiLM)."""

    def __init__(self, cin: int, cout: int, stride: int, cond: int = 0):
        super().__init__()
        self.conv1 = nn.Conv2d(cin + cond, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.shortcut = nn.Sequential()
        if stride != 1 or cin != cout:
            self.shortcut = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        tiled = cond[:, :, None, None].expand(-1, -1, x.size(2), x.size(3))
        y = F.relu(self.bn1(self.conv1(torch.cat([x, tiled], 1))))
        return F.relu(self.bn2(self.conv2(y)) + self.shortcut(x))


class VisionTower(nn.Module):
    """uint8 NHWC RGB and the instruction context -> [B, GRID * GRID, 64] feature tokens."""

    def __init__(self, cond: int = 32):
        super().__init__()
        self.size = INPUT
        self.stem = nn.Sequential(nn.Conv2d(5, 32, 3, 2, 1, bias=False), nn.BatchNorm2d(32), nn.ReLU())
        self.layer1 = ResBlock(32, 64, 2, cond)
        self.layer2 = ResBlock(64, 64, 1, cond)
        lin = torch.linspace(-1.0, 1.0, INPUT)
        self.register_buffer("coords_in", torch.stack(torch.meshgrid(lin, lin, indexing="xy")).unsqueeze(0))
        g = torch.linspace(-1.0, 1.0, GRID)
        self.register_buffer("coords_grid", torch.stack(torch.meshgrid(g, g, indexing="xy"), -1).reshape(-1, 2))

    def forward(self, image: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        x = image.permute(0, 3, 1, 2).float() / 127.5 - 1.0
        x = F.interpolate(x, size=(self.size, self.size), mode="area")
        x = torch.cat([x, self.coords_in.expand(x.size(0), -1, -1, -1)], 1)
        x = self.layer2(self.layer1(self.stem(x), cond), cond)
        return x.flatten(2).transpose(1, 2)


class LanguageModel(nn.Module):
    """Word embeddings, instruction-conditioned cross-attention over the image tokens, and the
    action-chunk head."""

    def __init__(self, vocab: int, width: int, heads: int, chunk: int, action_dim: int, state_dim: int):
        super().__init__()
        self.heads, self.width = heads, width
        self.embed = nn.Embedding(vocab, width, padding_idx=0)
        self.pos = nn.Parameter(torch.zeros(MAX_WORDS, width))
        self.context = nn.Sequential(nn.Linear(width, width), nn.ReLU(), nn.Linear(width, width))
        self.condition = nn.Linear(width, 32)  # what the vision tower's blocks read of the instruction
        self.query1 = nn.Linear(width, width)
        self.query2 = nn.Linear(width + 2 * heads, width)
        self.key = nn.Linear(width, width)
        self.value = nn.Linear(width, width)
        self.head = nn.Sequential(
            nn.Linear(2 * width + 2 * heads + 2 * KEYPOINTS + state_dim, 512), nn.ReLU(),
            nn.Linear(512, 512), nn.ReLU(), nn.Linear(512, chunk * action_dim))
        # Training's localisation head: the grasped object's table position from the keypoints
        # and the instruction.
        self.locate = nn.Sequential(nn.Linear(2 * KEYPOINTS + width, 128), nn.ReLU(), nn.Linear(128, 2))

    def attend(self, q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, coords: torch.Tensor):
        b, n = k.size(0), k.size(1)
        dh = self.width // self.heads
        qh = q.view(b, self.heads, 1, dh)
        kh = k.view(b, n, self.heads, dh).transpose(1, 2)
        vh = v.view(b, n, self.heads, dh).transpose(1, 2)
        w = torch.softmax((qh @ kh.transpose(2, 3)).squeeze(2) / (dh ** 0.5), -1)  # [B, H, N]
        out = (w.unsqueeze(2) @ vh).squeeze(2).reshape(b, self.width)
        where = (w @ coords).reshape(b, 2 * self.heads)
        return out, where

    def instruction(self, words: torch.Tensor) -> torch.Tensor:
        keep = (words > 0).float().unsqueeze(-1)
        e = self.embed(words) + self.pos[: words.size(1)]
        return self.context((e * keep).sum(1) / keep.sum(1).clamp_min(1.0))

    def fuse(self, tokens: torch.Tensor, ctx: torch.Tensor, coords: torch.Tensor):
        k, v = self.key(tokens), self.value(tokens)
        att1, where1 = self.attend(self.query1(ctx), k, v, coords)
        att2, where2 = self.attend(self.query2(torch.cat([ctx + att1, where1], 1)), k, v, coords)
        return torch.cat([ctx, att2, where2], 1), where1


class Policy(nn.Module):
    def __init__(self, vocab: Dict[str, int], action_q01: List[float], action_q99: List[float],
                 state_q01: List[float], state_q99: List[float], chunk: int = 4, width: int = 128, heads: int = 4):
        super().__init__()
        self.vocab = vocab
        self.max_words = MAX_WORDS
        self.chunk, self.action_dim = chunk, len(action_q01)
        self.vision_tower = VisionTower()
        self.multi_modal_projector = nn.Linear(64 + 2, width)
        self.language_model = LanguageModel(max(vocab.values()) + 1, width, heads, chunk, self.action_dim,
                                            len(state_q01))
        for name, lo, hi in (("action", action_q01, action_q99), ("state", state_q01, state_q99)):
            lo_t, hi_t = torch.tensor(lo), torch.tensor(hi)
            self.register_buffer(f"{name}_mid", (hi_t + lo_t) / 2)
            self.register_buffer(f"{name}_half", ((hi_t - lo_t) / 2).clamp_min(1e-6))

    def tokenize(self, instruction: List[str]) -> torch.Tensor:
        ids = torch.zeros(len(instruction), self.max_words, dtype=torch.long)
        for i, text in enumerate(instruction):
            clean = text.lower().replace(",", " ").replace(".", " ").replace("!", " ")
            for j, word in enumerate(clean.split()[: self.max_words]):
                ids[i, j] = self.vocab.get(word, 1)  # 1: an unknown word
        return ids

    def encode(self, image: torch.Tensor, state: torch.Tensor, instruction: List[str]):
        ctx = self.language_model.instruction(self.tokenize(instruction))
        feats = self.vision_tower(image, self.language_model.condition(ctx))
        coords = self.vision_tower.coords_grid
        tokens = self.multi_modal_projector(torch.cat([feats, coords.expand(feats.size(0), -1, -1)], 2))
        fused, where = self.language_model.fuse(tokens, ctx, coords)
        # Where each channel of the conditioned features peaks: a spatial softmax per channel.
        keypoints = (torch.softmax(feats.transpose(1, 2), -1) @ coords).flatten(1)
        s = ((state - self.state_mid) / self.state_half).clamp(-1.0, 1.0)
        return torch.cat([fused, keypoints, s], 1), torch.cat([keypoints, ctx], 1)

    def predict(self, image: torch.Tensor, state: torch.Tensor, instruction: List[str]):
        h, where = self.encode(image, state, instruction)
        out = self.language_model.head(h).view(-1, self.chunk, self.action_dim)
        return out, where

    def normalise_actions(self, action: torch.Tensor) -> torch.Tensor:
        return ((action - self.action_mid) / self.action_half).clamp(-1.0, 1.0)

    def forward(self, image: torch.Tensor, state: torch.Tensor, instruction: List[str]) -> torch.Tensor:
        return self.predict(image, state, instruction)[0]

    @torch.jit.export
    def loss(self, batch: Dict[str, torch.Tensor], instruction: List[str]) -> torch.Tensor:
        pred, _ = self.predict(batch["image"], batch["state"], instruction)
        return (pred - self.normalise_actions(batch["action"])).abs().mean([1, 2])

    @torch.jit.export
    def act(self, obs: Dict[str, torch.Tensor], instruction: List[str]) -> torch.Tensor:
        pred, _ = self.predict(obs["image"], obs["state"], instruction)
        return pred.clamp(-1.0, 1.0) * self.action_half + self.action_mid

    @torch.jit.export
    def features(self, batch: Dict[str, torch.Tensor], instruction: List[str]) -> torch.Tensor:
        return self.encode(batch["image"], batch["state"], instruction)[0]

    def locate(self, image: torch.Tensor, state: torch.Tensor, instruction: List[str]) -> torch.Tensor:
        """The grasped object's table (x, y) / half-width, from the keypoints and the instruction:
        training's auxiliary localisation loss, as the built-in base has one (not exported)."""
        _, cue = self.encode(image, state, instruction)
        return self.language_model.locate(cue)
