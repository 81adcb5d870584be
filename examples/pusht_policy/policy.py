"""The shipped PushT policy: flow-matching action chunks from the recorded state, in plain PyTorch.

It reads gym-pusht's `state` observation (agent x, y, block x, y, angle in [0, 2pi)), which the
replay buffer records for every frame, and predicts the next CHUNK absolute targets. Why this
design and not the image-token policy the tabletop uses is measured in
docs/results/2026-12-24-pusht-base.md: trained on the same 144 episodes and run from the same
100 starts, the token policy reached a mean max coverage of 0.60, an L1 chunk head on the state
0.73, this flow head 0.86.

- observation_encoder: the state as agent and block positions in [-1, 1] and the angle as its
  sine and cosine (the recorded angle wraps at 2pi), through a 2-layer MLP;
- projector: one linear map to the features the action head reads (`features()`);
- action_head: a velocity field v(x_t, t | features) over the chunk (CHUNK x 2 targets relative
  to the agent, in units of 64 px), trained by flow matching (x_t = (1 - t) x_0 + t y with
  x_0 ~ N(0, I), target y - x_0) and integrated at act time by FLOW_STEPS Euler steps from
  x_0 ~ N(0, TEMPERATURE^2 I).

Flow matching samples one of the ways around the T where a regression head averages them (the
L1 head's row). The exported methods (docs/byo-policy.md):
  loss(batch, instruction) -> [B]   the flow-matching loss, estimated at LOSS_DRAWS fixed
                                    (t, x_0) pairs held as buffers, so it is a deterministic
                                    function of the weights, as triage and unlearning need
  act(obs, instruction) -> [B, CHUNK, 2]  absolute targets; x_0 from torch's default generator,
                                    which vlaforget seeds per closed-loop episode
  features(batch, instruction) -> [B, WIDTH]
The instruction is accepted and unused: every PushT episode has the same task.
"""
from typing import Dict, List

import torch
import torch.nn as nn

CHUNK = 16        # predicted steps (LeRobot's diffusion_pusht horizon)
ACTION = 2
SCALE = 64.0      # target offsets from the agent, in px per unit
WIDTH = 256       # the observation features
HIDDEN = 512      # the action head's width
FLOW_STEPS = 10
TEMPERATURE = 0.5  # the sd of x_0 at act time: below 1 samples nearer the modes (docs/pusht.md)
LOSS_DRAWS = 8


def observation(state: torch.Tensor) -> torch.Tensor:
    """[B, 5] recorded state -> [B, 6]: positions in [-1, 1], the angle as sine and cosine."""
    angle = state[:, 4:5]
    return torch.cat([state[:, :4] / 256.0 - 1.0, torch.sin(angle), torch.cos(angle)], 1)


class ActionHead(nn.Module):
    """v(x_t, t | features): [B, WIDTH + CHUNK * ACTION + 1] -> [B, CHUNK * ACTION]."""

    def __init__(self):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(WIDTH + CHUNK * ACTION + 1, HIDDEN), nn.Mish(),
            nn.Linear(HIDDEN, HIDDEN), nn.Mish(),
            nn.Linear(HIDDEN, HIDDEN), nn.Mish(),
            nn.Linear(HIDDEN, CHUNK * ACTION))

    def forward(self, features: torch.Tensor, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([features, x, t], 1))


class Policy(nn.Module):
    """head "flow" (the shipped one) or "l1": the same network as a direct regressor of the
    chunk (x_t and t held at 0, an L1 loss, as ACT trains), the comparison in docs/pusht.md."""

    def __init__(self, seed: int = 0, head: str = "flow"):
        super().__init__()
        if head not in ("flow", "l1"):
            raise ValueError(f"head {head!r} is not flow or l1")
        self.head = head
        self.chunk = CHUNK
        self.flow_steps = FLOW_STEPS
        self.scale = SCALE
        self.temperature = TEMPERATURE
        self.observation_encoder = nn.Sequential(nn.Linear(6, WIDTH), nn.Mish(), nn.Linear(WIDTH, WIDTH), nn.Mish())
        self.projector = nn.Linear(WIDTH, WIDTH)
        self.action_head = ActionHead()
        g = torch.Generator().manual_seed(seed)
        self.register_buffer("loss_x0", torch.randn(LOSS_DRAWS, CHUNK * ACTION, generator=g))
        self.register_buffer("loss_t", (torch.arange(LOSS_DRAWS, dtype=torch.float32) + 0.5) / LOSS_DRAWS)

    def encode(self, state: torch.Tensor) -> torch.Tensor:
        return self.projector(self.observation_encoder(observation(state)))

    def target(self, batch: Dict[str, torch.Tensor]) -> torch.Tensor:
        """[B, CHUNK * ACTION]: the chunk's targets relative to the agent, scaled."""
        return ((batch["action"] - batch["state"][:, None, :2]) / self.scale).flatten(1)

    def flow_loss(self, f: torch.Tensor, y: torch.Tensor, x0: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """[B]: the squared error of the velocity at x_t = (1 - t) x0 + t y against y - x0."""
        v = self.action_head(f, (1 - t) * x0 + t * y, t)
        return ((v - (y - x0)) ** 2).mean(1)

    def regress(self, f: torch.Tensor) -> torch.Tensor:
        zero = torch.zeros([f.size(0), 1])
        return self.action_head(f, zero.expand(-1, self.chunk * 2), zero)

    def train_loss(self, batch: Dict[str, torch.Tensor], generator: torch.Generator) -> torch.Tensor:
        """[B]: the training objective with fresh draws of t and x_0 (Python only)."""
        f, y = self.encode(batch["state"]), self.target(batch)
        if self.head == "l1":
            return (self.regress(f) - y).abs().mean(1)
        t = torch.rand(y.size(0), 1, generator=generator)
        x0 = torch.randn(y.shape, generator=generator)
        return self.flow_loss(f, y, x0, t)

    @torch.jit.export
    def loss(self, batch: Dict[str, torch.Tensor], instruction: List[str]) -> torch.Tensor:
        f, y = self.encode(batch["state"]), self.target(batch)
        if self.head == "l1":
            return (self.regress(f) - y).abs().mean(1)
        total = torch.zeros(y.size(0))
        for k in range(self.loss_t.size(0)):
            t = self.loss_t[k].expand(y.size(0), 1)
            total = total + self.flow_loss(f, y, self.loss_x0[k].expand_as(y), t)
        return total / self.loss_t.size(0)

    @torch.jit.export
    def act(self, obs: Dict[str, torch.Tensor], instruction: List[str]) -> torch.Tensor:
        state = obs["state"]
        f = self.encode(state)
        if self.head == "l1":
            return self.regress(f).view(-1, self.chunk, 2) * self.scale + state[:, None, :2]
        x = self.temperature * torch.randn([state.size(0), self.chunk * 2])
        for k in range(self.flow_steps):
            t = torch.full([state.size(0), 1], k / self.flow_steps)
            x = x + self.action_head(f, x, t) / self.flow_steps
        return x.view(-1, self.chunk, 2) * self.scale + state[:, None, :2]

    @torch.jit.export
    def features(self, batch: Dict[str, torch.Tensor], instruction: List[str]) -> torch.Tensor:
        return self.encode(batch["state"])
