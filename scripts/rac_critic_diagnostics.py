"""Instrumented R-AC run behind README "What remained, and the fix: a critic wide enough".

    python scripts/rac_critic_diagnostics.py CRITIC_HIDDEN OUT.npz     # 20 agents, ~3-6 min
    python scripts/rac_critic_diagnostics.py --report OUT.npz [...]

The same 20 agents as scripts/rac_ablation.py's 20-agent rows: beta 0 and -0.001 x seeds 0-9,
lr 0.00025 / 0.0025, CartPole, 200-step cap, 2000 episodes, environment k on reset stream 1000 + k.
Per agent and episode it records the return, the mean policy entropy and mean |TD error| over the
episode's steps, the mean TD error, v(s_0), the TD error at a failing step, and whether the failure
was the cart leaving the track. Nothing it measures changes the run (no random draws).
"""
import json
import sys

import numpy as np
import torch

from rsrl_agent_node.algorithms import make_agents
from rsrl_env_node.vector_env import make_vector_env

EPISODES = 2000


def run(critic_hidden: int, out: str) -> None:
    torch.set_num_threads(1)
    rows = [dict(lr=0.00025, ratio=10, beta=b, seed=s) for b in (0.0, -0.001) for s in range(10)]
    K, N = len(rows), EPISODES
    ag = make_agents("r_ac", 4, 2, 16, beta=[r["beta"] for r in rows], gamma=0.99,
                     lr_actor=[r["lr"] for r in rows], lr_critic=[r["lr"] * r["ratio"] for r in rows],
                     seed=[r["seed"] for r in rows], critic_hidden=critic_hidden, variant="paper")
    env = make_vector_env("CartPole", K, 200, 0.5, "paper")
    obs = env.reset(seed=1000)
    rec = {name: np.full((K, N), np.nan) for name in
           ("ret", "entropy", "abs_td", "mean_td", "v0", "td_at_failure")}
    rec["failed_by_x"] = np.zeros((K, N), bool)
    acc = {name: np.zeros(K) for name in ("entropy", "abs_td", "mean_td", "n")}
    count, first_step = np.zeros(K, int), np.ones(K, bool)
    while (count < N).any():
        with torch.no_grad():
            x = torch.from_numpy(np.asarray(obs, np.float64).reshape(K, 1, 4))
            logits = ag.actor.forward_acting(x)
            p = torch.softmax(logits.reshape(K, -1), -1).numpy()
            entropy = -(p * np.log(np.clip(p, 1e-12, 1))).sum(1)
            if first_step.any():
                v = ag.critic.forward_acting(x)
                ids = np.flatnonzero(first_step & (count < N))
                rec["v0"][ids, count[ids]] = v.reshape(K).numpy()[ids]
                first_step[:] = False
        a = ag.act(obs)
        obs, r, term, trunc = env.step(a.numpy())
        ag.observe(r, obs, term, trunc)
        delta = ag.last_delta.numpy()
        acc["entropy"] += entropy
        acc["abs_td"] += np.abs(delta)
        acc["mean_td"] += delta
        acc["n"] += 1
        done = term | trunc
        if done.any():
            ids = np.flatnonzero(done & (count < N))
            c = count[ids]
            rec["ret"][ids, c] = ag.last_episode_return.numpy()[ids]
            for name in ("entropy", "abs_td", "mean_td"):
                rec[name][ids, c] = acc[name][ids] / acc["n"][ids]
            rec["td_at_failure"][ids, c] = np.where(term[ids], delta[ids], np.nan)
            rec["failed_by_x"][ids, c] = term[ids] & (np.abs(np.asarray(obs)[ids, 0]) > 2.4)
            for v in acc.values():
                v[ids] = 0
            count[ids] += 1
            first_step[ids] = True
            obs = env.reset(mask=done)
    np.savez(out, rows=json.dumps(rows), critic_hidden=critic_hidden, **rec)


def report(path: str) -> None:
    z = np.load(path)
    rows = json.loads(str(z["rows"]))
    print(f"== {path}: critic {int(z['critic_hidden'])} hidden units")
    for i, r in enumerate(rows):
        R = z["ret"][i]
        c = np.cumsum(np.insert(R, 0, 0))
        avg = (c[100:] - c[:-100]) / 100
        hit = np.flatnonzero(avg >= 195)
        if not hit.size:
            print(f"beta {r['beta']:6} seed {r['seed']}: never reached 195 (last-100 {avg[-1]:.0f})")
            continue
        reach = hit[0] + 100
        fell = bool((avg[hit[0]:] < 150).any())
        after = slice(reach, len(R))
        capped = R[after] >= 200
        fails = ~capped
        print(f"beta {r['beta']:6} seed {r['seed']}: reached at {reach:4d}, fell back {'YES' if fell else 'no '}; "
              f"entropy last 100 {z['entropy'][i, -100:].mean():.2f}; after reaching: "
              f"mean |td| on capped episodes {z['abs_td'][i, after][capped].mean():.3f}, "
              f"v(s0) {np.nanmean(z['v0'][i, after][capped]):.1f}, failed episodes {fails.sum()}, "
              f"of which by the track end {z['failed_by_x'][i, after][fails].mean() if fails.any() else 0:.2f}")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--report"]:
        for p in sys.argv[2:]:
            report(p)
    else:
        run(int(sys.argv[1]), sys.argv[2])
