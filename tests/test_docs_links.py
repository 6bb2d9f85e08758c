"""Every relative link in README.md and docs/*.md points at a file that exists, and every
`#anchor` at a heading of its target (GitHub's anchor rules). No ROS, well under a second."""
from __future__ import annotations

import re
from collections import Counter
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

FENCE = re.compile(r"^\s*(```|~~~)")
INLINE_CODE = re.compile(r"`[^`]*`")
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")


def prose_lines(text: str):
    """(line number, line) outside fenced code blocks."""
    in_fence = False
    for number, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            in_fence = not in_fence
            continue
        if not in_fence:
            yield number, line


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: markup dropped, lower case, punctuation removed except
    '-' and '_', each space a '-'."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)   # a link's text
    text = text.replace("`", "").replace("*", "")
    text = text.strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    seen: Counter = Counter()
    result = set()
    for _, line in prose_lines(path.read_text(encoding="utf-8")):
        match = HEADING.match(line)
        if not match:
            continue
        base = slug(match.group(2))
        result.add(base if seen[base] == 0 else f"{base}-{seen[base]}")
        seen[base] += 1
    return result


def links(path: Path):
    for number, line in prose_lines(path.read_text(encoding="utf-8")):
        for match in LINK.finditer(INLINE_CODE.sub("", line)):
            yield number, match.group(1)


def broken_links(path: Path) -> list[str]:
    problems = []
    for number, target in links(path):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):   # http:, https:, mailto:
            continue
        file_part, _, anchor = target.partition("#")
        linked = (path.parent / unquote(file_part)).resolve() if file_part else path
        where = f"{path.relative_to(ROOT)}:{number}: {target}"
        if not linked.exists():
            problems.append(f"{where}: no such file")
        elif anchor and linked.suffix == ".md" and anchor not in anchors(linked):
            problems.append(f"{where}: no heading with this anchor")
    return problems


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_links_resolve(page):
    assert broken_links(page) == []


def test_slug_follows_github():
    assert slug("env and agent in one process: `ros2 run rsrl_bringup env_agent`") == \
        "env-and-agent-in-one-process-ros2-run-rsrl_bringup-env_agent"
    assert slug("Sweeps on a Ray cluster: `rsrl sweep --ray`") == "sweeps-on-a-ray-cluster-rsrl-sweep---ray"
    assert slug("The log domain: what happens for |beta R| in the hundreds") == \
        "the-log-domain-what-happens-for-beta-r-in-the-hundreds"


def test_every_parameter_a_node_declares_is_in_the_nodes_reference():
    """docs/nodes.md is the parameters' reference: a parameter added to a node without a line there
    is one a user meets only through `ros2 param describe`."""
    reference = (ROOT / "docs" / "nodes.md").read_text()
    nodes = {"env_node": ROOT / "src/rsrl_env_node/rsrl_env_node/node.py",
             "agent_node": ROOT / "src/rsrl_agent_node/rsrl_agent_node/node.py",
             "eval_node": ROOT / "src/rsrl_eval_node/rsrl_eval_node/node.py"}
    missing = {}
    for node, source in nodes.items():
        text = source.read_text()
        declared = set(re.findall(r'declare\(self, "([a-z_]+)"', text))
        declared |= set(re.findall(r'^DOUBLE_ARRAYS = \(([^)]*)\)', text, re.M)[0].replace('"', "").replace(" ", "").split(",")) \
            if "DOUBLE_ARRAYS" in text else set()
        assert len(declared) >= 5, f"{node}: the pattern found only {sorted(declared)}"
        missing[node] = sorted(name for name in declared if name and f"`{name}`" not in reference)
    assert missing == {node: [] for node in nodes}
