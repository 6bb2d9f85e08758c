"""Long run: memory growth of env + agent + eval over N lockstep steps, and a lossless bag.

env_node (CartPole, lockstep, 200-step cap) + agent_node (default: training, R-REINFORCE; `--mode
eval`: frozen fresh weights) + eval_node (recording every message to MCAP) run as processes for
N steps (actions applied; default 1,000,000). Every `--sample-every` seconds the RSS of each node
is sampled (psutil). Reported per node: RSS after warm-up (the first sample past `--warmup` of
the steps), final RSS, peak, and ratio = final / after warm-up with target 1/0.98 = 1.0204 (flat:
after warm-up / final >= 0.98) -- an upper bound. The evaluator splits its recording into parts
(`--max-bag-episodes`, the node's max_bag_episodes): the MCAP writer's index grows with every
episode, a part's is freed when it is finished; the bag check reads all parts as one. At the end the bag is read back (bag_reader.read_bag): every
(env_id, episode, step) of episodes 0..last must be there exactly once, in order, every finished
episode summarised once with a return equal to its recorded rewards (the first episodes, before
discovery matched the evaluator with the agent, may lack their summary/actions: counted apart).

Usage: source env.sh; python bench/bench_long_run.py [--steps 1000000] [--mode train|eval]
       [--sample-every 5] [--warmup 0.1] [--json bench/out/long_run.json] [--keep-bag DIR]
Loop speed first: the run prints steps/s and the predicted time for 1,000,000 steps.
DDS stays on localhost with ROS_DOMAIN_ID from RSRL_BENCH_DOMAIN_ID, else a free domain it claims.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
from rsrl_common.dds_domain import claim_for_session  # noqa: E402  (env.sh puts it on the path)

DOMAIN_CLAIM = claim_for_session("RSRL_BENCH_DOMAIN_ID")  # a free domain unless you name one
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
for pkg in ("rsrl_agent_node", "rsrl_env_node", "rsrl_eval_node"):
    sys.path.insert(0, str(REPO / "src" / pkg))

NS = "/long_run"
TARGET = 1 / 0.98   # flat: RSS after warm-up / final RSS >= 0.98


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--mode", choices=("train", "eval"), default="train")
    p.add_argument("--sample-every", type=float, default=5.0, help="seconds between RSS samples")
    p.add_argument("--warmup", type=float, default=0.1, help="fraction of the steps before the reference RSS")
    p.add_argument("--max-episode-steps", type=int, default=200)
    p.add_argument("--json", type=Path, default=REPO / "bench" / "out" / "long_run.json")
    p.add_argument("--keep-bag", type=Path, default=None, help="copy the bag there (else deleted)")
    p.add_argument("--max-bag-episodes", type=int, default=None,
                   help="episodes per part of the recording (default: the eval node's, 5000)")
    return p.parse_args(argv)


class Progress:
    """Counts the actions applied from the agent's EpisodeSummary messages (length per episode)."""

    def __init__(self, node):
        from rsrl_common.topics import EPISODE_SUMMARY, STREAM_QOS
        from rsrl_msgs.msg import EpisodeSummary
        self.lock = threading.Lock()
        self.steps = 0
        self.summaries = []   # (env_id, episode, length, return)
        node.create_subscription(EpisodeSummary, f"{NS}/{EPISODE_SUMMARY}", self._on, STREAM_QOS)

    def _on(self, msg):
        with self.lock:
            self.steps += msg.length
            self.summaries.append((msg.env_id, msg.episode, msg.length, msg.episode_return))

    def get(self):
        with self.lock:
            return self.steps


def check_bag(path: Path) -> dict:
    """Lost / duplicated entries and summaries of the bag."""
    from rsrl_eval_node.bag_reader import read_bag
    contents = read_bag(path)
    keys = sorted(contents.episodes)   # (run_id, env_id, episode): one run here
    episodes = [k[2] for k in keys]
    out = {"bag_bytes": sum(Path(p).stat().st_size for p in contents.parts), "runs": len(contents.run_ids), "truncated": contents.truncated, "problems": contents.problems[:5],
           "episodes": len(keys), "episode_ids_contiguous": episodes == list(range(len(episodes))),
           "steps_recorded": 0, "steps_lost": 0, "steps_duplicated": 0, "actions_lost": 0,
           "actions_duplicated": 0, "finished_without_summary": 0, "summary_return_mismatch": 0,
           "summary_length_mismatch": 0, "summaries_duplicated": 0, "early_episodes_without_summary": 0}
    summary_topic = next((t for t, s in contents.topics.items() if s.endswith("EpisodeSummary")), None)
    n_summary_msgs = contents.message_counts.get(summary_topic, 0) if summary_topic else 0
    with_summary = [k for k in keys if contents.episodes[k].summary is not None]
    out["summaries_duplicated"] = n_summary_msgs - len(with_summary)
    first_summarised = min(with_summary) if with_summary else None
    for k in keys:
        ep = contents.episodes[k]
        steps = ep.steps
        out["steps_recorded"] += len(steps)
        expected = (max(steps) + 1) if steps else 0
        out["steps_duplicated"] += len(steps) - len(set(steps))
        out["steps_lost"] += expected - len(set(steps))
        if steps != list(range(expected)):
            out.setdefault("bad_episodes", []).append(k)
        a = ep.action_steps
        out["actions_duplicated"] += len(a) - len(set(a))
        if ep.finished:
            if ep.summary is None:
                if first_summarised is None or k < first_summarised:
                    out["early_episodes_without_summary"] += 1
                else:
                    out["finished_without_summary"] += 1
                continue
            s = ep.summary
            if s["length"] != ep.length:
                out["summary_length_mismatch"] += 1
            if abs(s["episode_return"] - ep.episode_return) > 1e-9:
                out["summary_return_mismatch"] += 1
            if first_summarised is not None and k > first_summarised:
                out["actions_lost"] += (ep.length + 1) - len(set(a))
    out["lossless"] = all(out[f] == 0 for f in (
        "steps_lost", "steps_duplicated", "actions_lost", "actions_duplicated", "finished_without_summary",
        "summary_return_mismatch", "summary_length_mismatch", "summaries_duplicated")) \
        and out["episode_ids_contiguous"] and not out["truncated"] and not out.get("bad_episodes")
    out.pop("bad_episodes", None) if not out.get("bad_episodes") else out.update(bad_episodes=out["bad_episodes"][:5])
    return out


def main(argv=None) -> int:
    args = parse_args(argv)
    import psutil
    from ros_support import spinning_node, start_node, wait_for

    work = Path(tempfile.mkdtemp(prefix="rsrl_long_run_"))
    bags = work / "bags"
    agent_params = ["-p", f"mode:={args.mode}", "-p", "log_every:=1000000"]
    if args.mode == "train":
        agent_params += ["-p", "algorithm:=r_reinforce", "-p", "beta:=-0.1", "-p", "lr_actor:=0.01"]
    procs = {}
    samples = []   # (t, steps, {node: rss})
    try:
        with spinning_node("long_run_watch") as node:
            progress = Progress(node)
            procs["eval"] = start_node("rsrl_eval_node", "eval_node", work, name="eval", ros_args=[
                "-p", f"bag_dir:={bags}", "-p", "report_period:=5.0", "-r", f"__ns:={NS}"]
                + (["-p", f"max_bag_episodes:={args.max_bag_episodes}"] if args.max_bag_episodes is not None else []))
            wait_for(lambda: "recording to" in procs["eval"].output, 60, "the evaluator", process=procs["eval"])
            procs["env"] = start_node("rsrl_env_node", "env_node", work, name="env", ros_args=[
                "-p", f"max_episode_steps:={args.max_episode_steps}", "-p", "seed:=0", "-r", f"__ns:={NS}"])
            wait_for(lambda: "first EnvStep recorded" in procs["eval"].output, 60, "the evaluator to record",
                     process=procs["eval"])
            procs["agent"] = start_node("rsrl_agent_node", "agent_node", work, name="agent",
                                        ros_args=agent_params + ["-r", f"__ns:={NS}"])
            ps = {name: psutil.Process(p.popen.pid) for name, p in procs.items()}
            wait_for(lambda: progress.get() > 0, 120, "the first episode", process=procs["agent"])
            t0, s0 = time.monotonic(), progress.get()
            print(f"loop running; sampling RSS every {args.sample_every:g} s until {args.steps} steps", flush=True)
            last_print = t0
            while True:
                steps = progress.get()
                now = time.monotonic()
                samples.append((now - t0, steps, {n: p.memory_info().rss for n, p in ps.items()}))
                for name, p in procs.items():
                    if not p.alive():
                        raise SystemExit(f"{name} exited:\n{p.output[-3000:]}")
                if now - last_print >= 30:
                    rate = (steps - s0) / (now - t0)
                    print(f"  {steps:>9} steps, {rate:.0f} steps/s, RSS MB "
                          + " ".join(f"{n} {r / 2**20:.1f}" for n, r in samples[-1][2].items()), flush=True)
                    last_print = now
                if steps >= args.steps:
                    break
                time.sleep(args.sample_every if steps > 0 else 0.5)
            t1, s1 = time.monotonic(), progress.get()
            # stop the agent first (the env then holds its step), then the evaluator (drain + close)
            procs["agent"].interrupt()
            time.sleep(1.0)
            received = list(progress.summaries)
            procs["eval"].interrupt(timeout=60)
            procs["env"].interrupt()
    finally:
        for p in procs.values():
            p.kill()

    rate = (s1 - s0) / (t1 - t0)
    warm_steps = max(1, int(args.warmup * args.steps))
    ref = next((s for s in samples if s[1] >= warm_steps), samples[0])
    final = samples[-1]
    nodes = {}
    targets = []
    for name in ("env", "agent", "eval"):
        peak = max(s[2][name] for s in samples)
        ratio = final[2][name] / ref[2][name]
        nodes[name] = {"rss_after_warmup_mb": ref[2][name] / 2**20, "rss_final_mb": final[2][name] / 2**20,
                       "rss_peak_mb": peak / 2**20, "ratio": ratio,
                       "rss_first_mb": samples[0][2][name] / 2**20}
        targets.append({"name": f"{name}_rss_growth_after_warmup", "ratio": ratio, "target": TARGET,
                        "met": ratio <= TARGET, "bound": "upper"})
    [bag] = [p for p in sorted(bags.glob("*.mcap")) if ".part-" not in p.name]   # the first part
    parts = sorted(bags.glob("*.mcap"))
    bag_check = check_bag(bag)   # read_bag reads every part
    bag_check["parts"] = len(parts)
    bag_check["summaries_received_by_bench"] = len(received)
    targets.append({"name": "bag_lossless", "ratio": 1.0 if bag_check["lossless"] else 0.0, "target": 1.0,
                    "met": bool(bag_check["lossless"]), "bound": "lower"})
    if args.keep_bag:
        args.keep_bag.mkdir(parents=True, exist_ok=True)
        for part in parts:
            shutil.copy2(part, args.keep_bag / part.name)
    shutil.rmtree(work, ignore_errors=True)

    result = {"steps": s1, "mode": args.mode, "algorithm": "r_reinforce" if args.mode == "train" else "frozen",
              "max_episode_steps": args.max_episode_steps, "seconds": t1 - t0, "steps_per_s": rate,
              "predicted_seconds_for_1M_steps": 1e6 / rate if rate > 0 else None,
              "warmup_steps": ref[1], "samples": len(samples), "nodes": nodes, "bag": bag_check,
              "targets": targets,
              "note": "ratio = final RSS / RSS after warm-up; target 1/0.98 = 1.0204 is an upper bound (flat: warm / final >= 0.98)"}
    print(f"\n{s1} steps in {t1 - t0:.0f} s: {rate:.0f} steps/s (mode {args.mode}); "
          f"1,000,000 steps would take ~{1e6 / rate / 60:.0f} min")
    print(f"{'node':6} {'first MB':>9} {'warm MB':>9} {'final MB':>9} {'peak MB':>9} {'ratio':>7}  target <= {TARGET:.4f}")
    for name, n in nodes.items():
        print(f"{name:6} {n['rss_first_mb']:9.1f} {n['rss_after_warmup_mb']:9.1f} {n['rss_final_mb']:9.1f} "
              f"{n['rss_peak_mb']:9.1f} {n['ratio']:7.3f}  {'met' if n['ratio'] <= TARGET else 'NOT met'}")
    print("bag: " + ", ".join(f"{k} {v}" for k, v in bag_check.items()))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2))
    print(f"wrote {args.json}")
    return 0 if all(t["met"] for t in targets) else 1


if __name__ == "__main__":
    raise SystemExit(main())
