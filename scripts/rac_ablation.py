"""R-AC ablation grid on CartPole (200-step cap): the rows of docs/r_ac.md.

    python scripts/rac_ablation.py BETAS CONFIGS SEEDS EPISODES OUT.npz
    python scripts/rac_ablation.py 0,-0.001 '[{"lr":0.00025,"ratio":10}]' 10 2000 out.npz

CONFIGS is a JSON list; each entry sets lr (actor), ratio (lr_critic = ratio x lr), optionally
ch (critic width), decay (step sizes / (1 + n/decay)), eps (Adam's), variant ("paper" |
"authors"), no_gamma_t (true: drop Alg. 2's gamma^t step factor) and terminal_value (authors' variant: Vbar stored at a terminal state). One batch of
len(BETAS) x len(CONFIGS) x SEEDS agents; environment k uses gymnasium's reset stream 1000 + k.
OUT.npz holds returns [agents, episodes] and the rows as JSON. Score with --score OUT.npz.
"""
import json
import sys
import time

import numpy as np
import torch

from rsrl_agent_node.algorithms import make_agents
from rsrl_env_node.vector_env import make_vector_env


def score(path):
    z = np.load(path)
    rows, R = json.loads(str(z["rows"])), z["returns"]
    keys = []
    for r in rows:
        k = tuple(sorted((a, b) for a, b in r.items() if a != "seed"))
        if k not in keys:
            keys.append(k)
    for k in keys:
        ks = [i for i, r in enumerate(rows) if tuple(sorted((a, b) for a, b in r.items() if a != "seed")) == k]
        reach, first, drop = 0, [], 0
        for r in R[ks]:
            c = np.cumsum(np.insert(r, 0, 0))
            m = (c[100:] - c[:-100]) / 100
            hit = np.flatnonzero(m >= 195)
            if hit.size:
                reach += 1
                first.append(hit[0] + 100)
                drop += bool((m[hit[0]:] < 150).any())
        med = np.median(first) if first else float("nan")
        print(f"{dict(k)}: reached {reach}/{len(ks)}, median episode {med:.0f}, dropped below 150 {drop}, "
              f"last-100 mean {R[ks, -100:].mean():.0f}")


if sys.argv[1:2] == ["--score"]:
    score(sys.argv[2])
    sys.exit(0)
torch.set_num_threads(1)

betas = [float(x) for x in sys.argv[1].split(",")]
cfgs = json.loads(sys.argv[2])
seeds, N, out = int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
rows = [dict(c, beta=b, seed=s) for b in betas for c in cfgs for s in range(seeds)]
hidden, ch = 16, rows[0].get("ch", 16)
assert all(r.get("ch", 16) == ch for r in rows), "one critic width per batch"
K = len(rows)
ag = make_agents("r_ac", 4, 2, hidden, beta=[r["beta"] for r in rows], gamma=0.99,
                 lr_actor=[r["lr"] for r in rows], lr_critic=[r["lr"] * r["ratio"] for r in rows],
                 seed=[r["seed"] for r in rows], critic_hidden=ch, variant=rows[0].get("variant", "paper"))
env = make_vector_env("CartPole", K, 200, 0.5, "paper")
lr0a, lr0c = ag.actor_opt.lr.numpy().copy(), ag.critic_opt.lr.numpy().copy()
tau = np.array([r.get("decay", 0) for r in rows], float)
eps = rows[0].get("eps")
if "terminal_value" in rows[0]:
    ag.terminal_value = rows[0]["terminal_value"]
if rows[0].get("no_gamma_t"):
    assert all(r.get("no_gamma_t") for r in rows), "one gamma^t setting per batch"
    ag.discount_updates = False
if eps:
    ag.actor_opt.eps = ag.critic_opt.eps = eps
obs = env.reset(seed=1000)
ret = np.full((K, N), np.nan)
count = np.zeros(K, int)
t0 = time.time()
steps = 0
while (count < N).any():
    a = ag.act(obs)
    obs, r, term, trunc = env.step(a.numpy())
    ag.observe(r, obs, term, trunc)
    steps += 1
    done = term | trunc
    if done.any():
        ids = np.flatnonzero(done & (count < N))
        ret[ids, count[ids]] = ag.last_episode_return.numpy()[ids]
        count[ids] += 1
        if tau.any():
            f = np.where(tau > 0, 1.0 / (1.0 + count / np.maximum(tau, 1)), 1.0)
            ag.actor_opt.lr = lr0a * f
            ag.critic_opt.lr = lr0c * f
        obs = env.reset(mask=done)
    if steps % 20000 == 0:
        print(f"{steps} steps, mean count {count.mean():.0f}, {time.time()-t0:.0f}s", flush=True)
np.savez(out, returns=ret, rows=json.dumps(rows))
print("done", time.time() - t0)
