"""CleanRL-style PPO (continuous actions) on SnakeAvoid's native vector env, in one file.

    python examples/cleanrl_ppo.py --total-timesteps 200000

`gym.make_vec("SnakeAvoid-v0", num_envs=N)` steps all N sub-envs in Rust. Same-step autoreset:
an ended sub-env's observation is already its next episode's first, its last one is in
`infos["final_obs"]` (where `infos["_final_obs"]`), which bootstraps truncated episodes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
import tyro
from gymnasium.vector import AutoresetMode
from torch import nn
from torch.distributions.normal import Normal

import snake_avoid  # noqa: F401  (registers SnakeAvoid-v0 and -v1)


@dataclass
class Args:
    env_id: str = "SnakeAvoid-v0"
    total_timesteps: int = 200_000
    num_envs: int = 16
    num_steps: int = 64  # rollout length per sub-env
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    num_minibatches: int = 4
    update_epochs: int = 4
    clip_coef: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    seed: int = 1


def layer(n_in: int, n_out: int, std: float = 2**0.5) -> nn.Linear:
    lin = nn.Linear(n_in, n_out)
    nn.init.orthogonal_(lin.weight, std)
    nn.init.constant_(lin.bias, 0.0)
    return lin


class Agent(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int) -> None:
        super().__init__()
        self.critic = nn.Sequential(layer(obs_dim, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, 1, 1.0))
        self.actor_mean = nn.Sequential(
            layer(obs_dim, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, act_dim, 0.01)
        )
        self.actor_logstd = nn.Parameter(torch.zeros(1, act_dim))

    def value(self, x: torch.Tensor) -> torch.Tensor:
        return self.critic(x).flatten()

    def act(self, x: torch.Tensor, action: torch.Tensor | None = None) -> tuple[torch.Tensor, ...]:
        mean = self.actor_mean(x)
        dist = Normal(mean, self.actor_logstd.expand_as(mean).exp())
        action = dist.sample() if action is None else action
        return action, dist.log_prob(action).sum(1), dist.entropy().sum(1), self.value(x)


def main(args: Args) -> None:
    # Env: native vector env, same-step autoreset, Gymnasium's episode statistics.
    envs = gym.make_vec(args.env_id, num_envs=args.num_envs, autoreset_mode=AutoresetMode.SAME_STEP)
    envs = gym.wrappers.vector.RecordEpisodeStatistics(envs)
    obs_dim, act_dim = envs.single_observation_space.shape[0], envs.single_action_space.shape[0]
    torch.manual_seed(args.seed)
    agent = Agent(obs_dim, act_dim)
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)

    # Storage for one rollout.
    S, N = args.num_steps, args.num_envs
    obs, actions = torch.zeros((S, N, obs_dim)), torch.zeros((S, N, act_dim))
    logprobs, rewards, dones, values = (torch.zeros((S, N)) for _ in range(4))

    next_obs = torch.tensor(envs.reset(seed=args.seed)[0])
    next_done = torch.zeros(N)
    global_step, start = 0, time.time()
    for iteration in range(1, max(1, args.total_timesteps // (S * N)) + 1):
        # Rollout.
        for t in range(S):
            global_step += N
            obs[t], dones[t] = next_obs, next_done
            with torch.no_grad():
                action, logprobs[t], _, values[t] = agent.act(next_obs)
            actions[t] = action
            o, r, terminated, truncated, infos = envs.step(action.clamp(-1, 1).numpy())
            r = r.copy()
            for i in np.where(infos.get("_final_obs", np.zeros(N, bool)) & truncated)[0]:
                with torch.no_grad():  # a truncated episode goes on in the value of its last observation
                    r[i] += args.gamma * agent.value(torch.tensor(infos["final_obs"][i])[None]).item()
            rewards[t] = torch.tensor(r, dtype=torch.float32)
            next_obs, next_done = torch.tensor(o), torch.tensor(terminated | truncated, dtype=torch.float32)
            for i in np.where(infos.get("_episode", np.zeros(N, bool)))[0]:
                episode = infos["episode"]
                print(f"step {global_step}: episode return {episode['r'][i]:.2f}, length {episode['l'][i]}")

        # Advantages (GAE): dones[t] marks obs[t] as an episode's first.
        with torch.no_grad():
            advantages, last = torch.zeros((S, N)), torch.zeros(N)
            next_value = agent.value(next_obs)
            for t in reversed(range(S)):
                not_done = 1.0 - (next_done if t == S - 1 else dones[t + 1])
                following = next_value if t == S - 1 else values[t + 1]
                delta = rewards[t] + args.gamma * following * not_done - values[t]
                advantages[t] = last = delta + args.gamma * args.gae_lambda * not_done * last
            returns = advantages + values

        # Update: clipped surrogate, value loss, entropy bonus, over shuffled minibatches.
        b_obs, b_actions = obs.reshape(-1, obs_dim), actions.reshape(-1, act_dim)
        b_logprobs, b_adv, b_ret = logprobs.reshape(-1), advantages.reshape(-1), returns.reshape(-1)
        batch, minibatch = S * N, S * N // args.num_minibatches
        for _ in range(args.update_epochs):
            for mb in torch.randperm(batch).split(minibatch):
                _, newlogprob, entropy, newvalue = agent.act(b_obs[mb], b_actions[mb])
                ratio = (newlogprob - b_logprobs[mb]).exp()
                adv = (b_adv[mb] - b_adv[mb].mean()) / (b_adv[mb].std() + 1e-8)
                pg_loss = torch.max(-adv * ratio, -adv * ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef)).mean()
                v_loss = 0.5 * ((newvalue - b_ret[mb]) ** 2).mean()
                loss = pg_loss - args.ent_coef * entropy.mean() + args.vf_coef * v_loss
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                optimizer.step()
        sps = int(global_step / (time.time() - start))
        print(f"iteration {iteration}: {global_step} steps, {sps} steps/s, value loss {v_loss.item():.3f}")
    envs.close()


if __name__ == "__main__":
    main(tyro.cli(Args))
