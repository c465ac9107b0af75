"""The documents' code runs: every fenced block of README.md and docs/*.md.

- ```python blocks run in order, in one namespace and one fresh process per file (so that a file's
  JAX settings stay in it), with the repository root as the working directory. A failing block is
  reported with its file and line.
- ```bash, ```sh and ```console blocks: every command is parsed by the argument parser of the
  command it runs (``pi2jax.train.parser()`` and the like), and the commands that take seconds run
  as written, in a temporary copy of the repository's documents. Commands that take minutes (a
  100-update run, the benchmarks, the reproduction) and the set-up commands (installs, the test
  suite itself) are parsed only: :func:`how_checked` says which, and why.
- Plain ``` blocks are output samples and usage lines; they must not look like commands, and the
  usage lines must be what the parsers print.

The executing tests of a file whose blocks take more than about 30 s are in the full tier, in files
of their own (tests/test_docs_library.py, tests/test_docs_commands.py) so that the two test
processes share them out.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple
from unittest import mock

import pytest

ROOT = Path(__file__).resolve().parents[1]
FILES = ["README.md", *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md"))]
SHELL = ("bash", "sh", "console")
# Files whose commands take more than about 30 s on a 2-core CPU. Every document's python blocks
# compile roll-outs, so they all run in the full tier (tests/test_docs_library.py).
SLOW_COMMANDS = {"README.md", "docs/cli.md"}
# The launcher's demo in docs/cluster.md: tests/test_distributed.py runs it as written (its --out in
# a temporary directory) and compares its files with one process's, so it is not run twice.
LAUNCH_DEMO = ("python -m pi2jax.launch --processes 2 -- --task phantom_viapoint --updates 2 --no-plots "
               "--out runs/cluster_demo")
MAX_UPDATES = 10  # a pi2jax.train command with more updates is parsed, not run
FENCE = re.compile(r"^(\s*)```\s*([\w+-]*)\s*$")


class Block(NamedTuple):
    path: str
    line: int  # of the block's first line of code, 1-based
    lang: str
    text: str


def blocks(path: str) -> list[Block]:
    """The fenced blocks of a file, with indentation (blocks inside list items) removed."""
    out, lines, i = [], (ROOT / path).read_text().splitlines(), 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, lang, start = len(m.group(1)), m.group(2).lower(), i + 1
        i += 1
        while i < len(lines) and lines[i].strip() != "```":
            i += 1
        assert i < len(lines), f"{path}:{start}: unclosed code block"
        text = "\n".join(line[indent:] for line in lines[start:i])
        out.append(Block(path, start + 1, lang, text))
        i += 1
    return out


def commands(block: Block) -> list[tuple[int, str]]:
    """(line, command) of a shell block: continuation lines joined, comments and output dropped."""
    out, pending, first = [], "", 0
    for n, raw in enumerate(block.text.splitlines(), block.line):
        line = raw.rstrip()
        if block.lang == "console":
            if not pending:
                if not line.startswith("$ "):
                    continue  # output
                line = line[2:]
        if not pending and (not line.strip() or line.lstrip().startswith("#")):
            continue
        if not pending:
            first = n
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        out.append((first, (pending + line).strip()))
        pending = ""
    return out


def all_commands() -> list[tuple[str, int, str]]:
    return [(b.path, line, cmd) for path in FILES for b in blocks(path) if b.lang in SHELL
            for line, cmd in commands(b)]


def segments(cmd: str) -> list[list[str]]:
    """The simple commands of a line (split at ``&&``), environment assignments dropped."""
    out, current = [], []
    for token in shlex.split(cmd, comments=True):
        if token == "&&":
            out.append(current)
            current = []
        else:
            current.append(token)
    out.append(current)
    env = re.compile(r"[A-Z_][A-Z0-9_]*=")
    for seg in out:
        while seg and env.match(seg[0]):
            seg.pop(0)
    return [seg for seg in out if seg]


def _flag(argv: list[str], name: str) -> str | None:
    for i, token in enumerate(argv):
        if token == name and i + 1 < len(argv):
            return argv[i + 1]
        if token.startswith(name + "="):
            return token.split("=", 1)[1]
    return None


def how_checked(cmd: str) -> str | None:
    """None when the test suite runs ``cmd``; else why it is only parsed."""
    for seg in segments(cmd):
        if seg[0] in ("pip", ".", "source", "bash") or seg[:3] == ["python3", "-m", "venv"]:
            return "a set-up command (an install or CI's whole run): parsed, not run"
        if seg[:3] == ["python", "-m", "pytest"]:
            return "the test suite itself: not run from inside it"
        if seg[0] == "srun":
            return "a SLURM job step: it needs a cluster"
        if " ".join(seg) == LAUNCH_DEMO:
            return "the launcher's demo: run and compared with one process by tests/test_distributed.py"
        if seg[:3] == ["python", "-m", "pi2jax.train"] and _flag(seg, "--coordinator") is not None:
            return "one process of a run over several machines: it waits for the others"
        if seg[0] == "python" and len(seg) > 1 and seg[1].endswith(".py"):
            return "the example script: run by tests/test_library_api.py"
        module = seg[2] if seg[:2] == ["python", "-m"] and len(seg) > 2 else ""
        if module.startswith("benchmarks."):
            return "a benchmark: minutes on a 2-core CPU"
        if module in ("pi2jax.train", "pi2jax.launch"):
            updates = _flag(seg, "--updates")
            if updates is None or int(updates) > MAX_UPDATES:
                return f"more than {MAX_UPDATES} PI² updates: minutes on a 2-core CPU"
        if module == "pi2jax.replay" and _flag(seg, "--render") is not None:
            return "--render needs an OpenGL backend (EGL or OSMesa)"
    return None


class _Parsed(Exception):
    pass


def _parse_with_main(main, argv: list[str]) -> argparse.Namespace:
    """The arguments a ``main(argv)`` that builds its parser inside accepts: stopped right after
    its ``parse_args``."""
    parse = argparse.ArgumentParser.parse_args

    def parse_then_stop(self, args=None, namespace=None):
        raise _Parsed(parse(self, args, namespace))

    with mock.patch.object(argparse.ArgumentParser, "parse_args", parse_then_stop):
        try:
            main(argv)
        except _Parsed as done:
            return done.args[0]
    raise AssertionError("main() returned without parsing its arguments")


def accept(seg: list[str]) -> None:
    """Parse one simple command with its own argument parser; raise AssertionError if it refuses."""
    if seg[0] in ("pip", ".", "source") or seg[:3] == ["python3", "-m", "venv"]:
        return
    if seg[0] == "bash":
        assert (ROOT / seg[1]).is_file(), f"no script {seg[1]}"
        return
    if seg[0] == "srun":  # a SLURM job step: srun's own options, then the command
        assert "python" in seg, f"srun of no project command: {shlex.join(seg)}"
        seg = seg[seg.index("python"):]
    assert seg[0] == "python", f"not a command of this project: {shlex.join(seg)}"
    if seg[1].endswith(".py"):
        assert (ROOT / seg[1]).is_file(), f"no script {seg[1]}"
        module, argv = ".".join(Path(seg[1]).with_suffix("").parts), seg[2:]
    else:
        assert seg[1] == "-m", f"not a command of this project: {shlex.join(seg)}"
        module, argv = seg[2], seg[3:]
    if module == "pytest":
        return
    assert module.split(".")[0] in ("pi2jax", "benchmarks", "examples"), f"unknown module {module}"
    mod = importlib.import_module(module)
    try:
        if hasattr(mod, "parser"):
            args = mod.parser().parse_args(argv)
        else:
            args = _parse_with_main(mod.main, argv)
    except SystemExit as err:
        raise AssertionError(f"{module} refuses {shlex.join(argv)} (exit {err.code})") from None
    if module == "pi2jax.launch":  # the train arguments after --, by train's own parser
        module, args = "pi2jax.train", importlib.import_module("pi2jax.train").parser().parse_args(
            args.train[1:] if args.train[:1] == ["--"] else args.train)
    if module == "pi2jax.train" and args.task is not None:
        from pi2jax.tasks import factory

        factory(args.task)  # a known task, or an importable module:function
    policies = getattr(args, "policy", None)
    for policy in policies if isinstance(policies, list) else [policies] * (policies is not None):
        if policy.parts[0] == "docs":
            assert (ROOT / policy).is_file(), f"no committed policy {policy}"


def test_every_block_has_a_known_kind():
    for path in FILES:
        for b in blocks(path):
            assert b.lang in ("python", "", *SHELL), f"{path}:{b.line}: block of kind {b.lang!r}"


def test_plain_blocks_are_not_commands():
    looks_like_a_command = re.compile(r"^\s*(\$ |python3? |pip |bash |\.\s|source )")
    for path in FILES:
        for b in blocks(path):
            if b.lang == "":
                bad = [line for line in b.text.splitlines() if looks_like_a_command.match(line)]
                assert not bad, f"{path}:{b.line}: a plain block holds a command: {bad[0]!r}"


def test_usage_lines_are_the_parsers_own():
    """Each plain block of docs/cli.md that starts with "usage:" is what its parser prints."""
    found = 0
    for b in blocks("docs/cli.md"):
        if b.lang == "" and b.text.startswith("usage: python -m "):
            module = b.text.split()[3]
            with mock.patch.dict(os.environ, {"COLUMNS": "100"}):
                usage = importlib.import_module(module).parser().format_usage()
            assert b.text.split() == usage.split(), f"docs/cli.md:{b.line}: usage of {module}"
            found += 1
    assert found == 3


def test_the_setup_commands_are_there():
    """CI runs the second one; both are kept as they are."""
    readme = [cmd for path, _, cmd in all_commands() if path == "README.md"]
    venv = "python3 -m venv .venv && . .venv/bin/activate && "
    assert readme[0] == venv + "pip install . && python -m pi2jax.train --task phantom_viapoint"
    assert readme[1] == venv + 'pip install ".[test]" && python -m pytest -q --full'


@pytest.mark.parametrize("path,line,cmd", all_commands(),
                         ids=[f"{p}:{n}" + ("" if how_checked(c) is None else "-parsed-only")
                              for p, n, c in all_commands()])
def test_command_is_accepted(path, line, cmd):
    """Every command of the documents is accepted by its own argument parser. Those that
    :func:`how_checked` names (minutes long, or set-up) are only parsed, here; the others also run,
    in :func:`test_commands_run`."""
    reason = how_checked(cmd)
    if reason is not None:
        print(f"{path}:{line}: parsed, not run: {reason}")
    for seg in segments(cmd):
        try:
            accept(seg)
        except AssertionError as err:
            raise AssertionError(f"{path}:{line}: {cmd}\n{err}") from None


def _env() -> dict:
    """The environment of the documents' commands: the repository importable, and ``python`` the
    interpreter running the tests (its virtual environment's, even when it is not activated)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    return env


RUN_FILES = [p for p in FILES
             if any(how_checked(c) is None for q, _, c in all_commands() if q == p)]


def run_commands(path, tmp_path):
    """The file's quick commands, in order, as written, in a temporary directory holding a copy of
    the repository's docs/ (committed policies), with the repository on PYTHONPATH."""
    shutil.copytree(ROOT / "docs", tmp_path / "docs")
    for p, line, cmd in all_commands():
        if p != path or how_checked(cmd) is not None:
            continue
        run = subprocess.run(cmd, shell=True, cwd=tmp_path, env=_env(), capture_output=True,
                             text=True, timeout=900)
        assert run.returncode == 0, (f"{path}:{line}: {cmd}\nexit {run.returncode}\n"
                                     f"{run.stdout[-3000:]}\n{run.stderr[-3000:]}")


# The files whose commands take long run in tests/test_docs_commands.py (the full tier): a file of
# their own, so that the test processes share them out.
@pytest.mark.parametrize("path", [p for p in RUN_FILES if p not in SLOW_COMMANDS])
def test_commands_run(path, tmp_path):
    run_commands(path, tmp_path)


RUNNER = """
import json, sys, traceback
path, blocks = sys.argv[1], json.loads(sys.argv[2])
namespace = {"__name__": "__main__"}
for line, code in blocks:
    try:
        exec(compile("\\n" * (line - 1) + code, path, "exec"), namespace)
    except BaseException:
        traceback.print_exc()
        print(f"{path}:{line}: this python block failed", file=sys.stderr)
        sys.exit(1)
"""

PY_FILES = [p for p in FILES if any(b.lang == "python" for b in blocks(p))]


def run_python_blocks(path):
    code = [(b.line, b.text) for b in blocks(path) if b.lang == "python"]
    run = subprocess.run([sys.executable, "-c", RUNNER, path, json.dumps(code)], cwd=ROOT,
                         env=_env(), capture_output=True, text=True, timeout=1800)
    assert run.returncode == 0, f"{run.stderr[-6000:]}\n{run.stdout[-2000:]}"


# The files whose blocks take long run in tests/test_docs_library.py (the full tier).
def test_the_python_blocks_are_found():
    """The files whose python blocks tests/test_docs_library.py runs: never an empty set."""
    assert {"README.md", "docs/library.md"} <= set(PY_FILES)


def test_links_resolve():
    """Relative links and images of the documents point at files of the repository."""
    link = re.compile(r"\]\(([^)\s]+)\)")
    for path in [*FILES, "REPRODUCTION.md"]:
        text = (ROOT / path).read_text()
        for target in link.findall(text):
            if re.match(r"[a-z]+:", target) or target.startswith("#"):
                continue
            file = target.split("#")[0]
            assert (ROOT / path).parent.joinpath(file).exists(), f"{path}: broken link {target}"


def test_the_project_speaks_of_itself_only():
    """The project names only itself: no tracker numbers, no words of a work list, no notes or paths
    from outside the repository, in the documents or in any source, model or configuration file."""
    banned = re.compile(r"(?i:\bissue #?\d+|\btargets\b|\bdesign\.md)|\bMISSED\b"
                        r"|/work/|/tmp/|/home/")
    sources = [p for folder in ("pi2jax", "benchmarks", "tests", "examples", "robots", ".ci")
               for p in sorted((ROOT / folder).rglob("*")) if p.is_file() and p.suffix in (".py", ".xml", ".md", ".json", "")]
    paths = [*FILES, "REPRODUCTION.md", "pyproject.toml",
             *(str(p.relative_to(ROOT)) for p in sources if p.name != "test_docs.py")]
    for path in paths:
        for n, line in enumerate((ROOT / path).read_text(errors="replace").splitlines(), 1):
            assert not banned.search(line), f"{path}:{n}: {line.strip()}"


def test_readme_stays_short():
    text = (ROOT / "README.md").read_text()
    assert len(text.encode()) <= 12_500
    for marker in ("<!-- reproduction:phantom_viapoint:begin -->",
                   "<!-- reproduction:phantom_viapoint:end -->"):
        assert text.count(marker) == 1
