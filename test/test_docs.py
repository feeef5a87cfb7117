"""The documentation against the repository (plain: no rclpy, no build needed).

For README.md and every docs/*.md:

- every command in a shell code block (or an inline code span that reads
  as one) that names a tspfl executable names one that exists: a
  ``console_scripts`` entry of some
  src/*/setup.py (and with ``ros2 run PKG EXE``, one of PKG's);
  ``python -m MODULE`` names a module of src/, ``python PATH`` a file;
- every relative link and image resolves, and a ``#anchor`` into a
  Markdown page names one of its headings;
- every ``make TARGET`` named (in code blocks and inline code) is a target
  of the Makefile;
- the README stays short, and no page points outside the repository.

The checkers are plain functions of the text; the ``*_catches_*`` tests
feed them broken text to show they can fail.
"""

from __future__ import annotations

import ast
import re
import shlex
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / 'README.md'] + sorted((REPO / 'docs').glob('*.md'))
SHELL_LANGS = {'', 'bash', 'sh', 'shell', 'console', 'zsh'}
#: words that look like a tspfl executable: checked against the declared ones
EXECUTABLE_LIKE = re.compile(r'^(tspfl_\w+|\w+_node|plan_client)$')
#: the developers' rule: the product refers to no sessions, issues or reviews
HISTORY = re.compile(r'\bsession [0-9]|\bissue [0-9]|\bsince session|\bthis session'
                     r'|\(issue|\bsession-[0-9]', re.IGNORECASE)


# -- what the repository declares ----------------------------------------------

def console_scripts() -> dict[str, set[str]]:
    """package -> executables, read from each src/*/setup.py's entry_points
    literal (the same list colcon installs)."""
    found: dict[str, set[str]] = {}
    for setup in sorted((REPO / 'src').glob('*/setup.py')):
        tree = ast.parse(setup.read_text())
        package = setup.parent.name
        for node in ast.walk(tree):
            if isinstance(node, ast.Dict):
                for key, value in zip(node.keys, node.values):
                    if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                        for item in ast.literal_eval(value):
                            found.setdefault(package, set()).add(item.split('=', 1)[0].strip())
    return found


def make_targets(makefile: Path = REPO / 'Makefile') -> set[str]:
    targets = set()
    for line in makefile.read_text().splitlines():
        m = re.match(r'^([A-Za-z0-9_.-]+(?:\s+[A-Za-z0-9_.-]+)*)\s*:(?!=)', line)
        if m and not line.startswith('\t'):
            targets.update(t for t in m.group(1).split() if not t.startswith('.'))
    return targets


def python_modules() -> set[str]:
    """Dotted names of every module and package under src/<pkg>/<pkg>/."""
    names = set()
    for init in (REPO / 'src').glob('*/*/__init__.py'):
        root = init.parent.parent
        for path in init.parent.rglob('*.py'):
            rel = path.relative_to(root).with_suffix('')
            parts = list(rel.parts)
            if parts[-1] == '__init__':
                parts = parts[:-1]
            names.add('.'.join(parts))
    return names


# -- reading Markdown ---------------------------------------------------------

def code_blocks(text: str) -> list[tuple[str, str]]:
    """(language, body) of every fenced code block."""
    return [(m.group(1).strip().lower(), m.group(2))
            for m in re.finditer(r'^```([^\n`]*)\n(.*?)^```', text, re.S | re.M)]


def prose(text: str) -> str:
    """The text without its fenced code blocks."""
    return re.sub(r'^```[^\n`]*\n.*?^```', '', text, flags=re.S | re.M)


def inline_code(text: str) -> list[str]:
    return re.findall(r'`([^`\n]+)`', prose(text))


def commands(body: str) -> list[list[str]]:
    """The simple commands of a shell block: continuation lines joined,
    comments and prompts dropped, split on | && || ; into word lists."""
    out = []
    joined = re.sub(r'\\\n', ' ', body)
    for line in joined.splitlines():
        line = re.sub(r'^\s*\$\s+', '', line)
        try:
            words = shlex.split(line, comments=True)
        except ValueError:
            words = line.split()
        current: list[str] = []
        for word in words:
            if word in ('|', '&&', '||', ';', '&'):
                if current:
                    out.append(current)
                current = []
            else:
                current.append(word)
        if current:
            out.append(current)
    return out


def slug(heading: str) -> str:
    """GitHub's anchor for a heading."""
    text = re.sub(r'\[([^\]]*)\]\([^)]*\)', r'\1', heading.strip())
    text = text.replace('`', '').replace('*', '')
    text = text.lower()
    text = re.sub(r'[^\w\- ]', '', text)
    return text.replace(' ', '-')


def anchors(text: str) -> set[str]:
    seen: dict[str, int] = {}
    result = set()
    for m in re.finditer(r'^#{1,6}\s+(.+?)\s*#*\s*$', prose(text), re.M):
        base = slug(m.group(1))
        n = seen.get(base, 0)
        result.add(base if n == 0 else f'{base}-{n}')
        seen[base] = n + 1
    return result


# -- the checks, as functions of a page ---------------------------------------

def command_snippets(text: str) -> list[list[str]]:
    """The commands of every shell code block, and the inline code spans
    that read as a command (``ros2 run ...``, or an executable-like word
    followed by arguments: a lone word may be a package name)."""
    found = []
    for lang, body in code_blocks(text):
        if lang in SHELL_LANGS:
            found += commands(body)
    for span in inline_code(text):
        for words in commands(span):
            if words[:2] == ['ros2', 'run'] or (len(words) >= 2 and EXECUTABLE_LIKE.match(words[0])):
                found.append(words)
    return found


def executable_problems(text: str, scripts: dict[str, set[str]],
                        modules: set[str], repo: Path = REPO) -> list[str]:
    every = set().union(*scripts.values()) if scripts else set()
    problems = []
    for words in command_snippets(text):
        while words and re.match(r'^[A-Z_][A-Z0-9_]*=', words[0]):
            words = words[1:]              # VAR=value command ...
        if not words:
            continue
        if words[:2] == ['ros2', 'run'] and len(words) >= 4:
            package, exe = words[2], words[3]
            if package.startswith('<') or exe.startswith('<'):
                continue                # a placeholder: ros2 run <pkg> <executable>
            if exe not in scripts.get(package, set()):
                problems.append(f'ros2 run {package} {exe}: {package} declares no '
                                f'executable {exe!r} (it has: '
                                f'{sorted(scripts.get(package, []))})')
            continue
        if words[0] in ('python', 'python3') and len(words) >= 2:
            if words[1] == '-m' and len(words) >= 3:
                module = words[2]
                if module.startswith('tspfl') and module not in modules:
                    problems.append(f'python -m {module}: no such module in src/')
            elif not words[1].startswith('-') and words[1].endswith('.py'):
                if not (repo / words[1]).is_file():
                    problems.append(f'python {words[1]}: no such file')
            continue
        if EXECUTABLE_LIKE.match(words[0]) and words[0] not in every:
            problems.append(f'{words[0]}: not an executable of any package '
                            f'(declared: {sorted(every)})')
    return problems


def link_problems(page: Path, text: str) -> list[str]:
    problems = []
    targets = re.findall(r'!?\[[^\]]*\]\(([^)\s]+)(?:\s+"[^"]*")?\)', prose(text))
    targets += re.findall(r'<img\s[^>]*src="([^"]+)"', prose(text))
    for target in targets:
        if re.match(r'^[a-z][a-z0-9+.-]*:', target):
            continue                        # http:, https:, mailto:
        path_part, _, anchor = target.partition('#')
        if not path_part:
            if anchor not in anchors(text):
                problems.append(f'{target}: no heading #{anchor} in this page')
            continue
        dest = page.parent / path_part
        if not dest.exists():
            problems.append(f'{target}: {dest} does not exist')
            continue
        if anchor and dest.suffix == '.md' and anchor not in anchors(dest.read_text()):
            problems.append(f'{target}: no heading #{anchor} in {dest.name}')
    for target in re.findall(r'\]\((\.\./[^)]*)\)', prose(text)):
        if not (page.parent / target).resolve().is_relative_to(REPO):
            problems.append(f'{target}: points outside the repository')
    return problems


def make_problems(text: str, targets: set[str]) -> list[str]:
    snippets = [body for lang, body in code_blocks(text) if lang in SHELL_LANGS]
    snippets += inline_code(text)
    problems = []
    for snippet in snippets:
        for m in re.finditer(r'(?:^|[\s;&|(])make\s+([A-Za-z][\w.-]*)', snippet):
            if m.group(1) not in targets:
                problems.append(f'make {m.group(1)}: no such target in the Makefile')
    return problems


# -- the tests --------------------------------------------------------------------

@pytest.fixture(scope='module')
def declared():
    return console_scripts(), python_modules(), make_targets()


def test_the_repository_declares_what_the_checks_use(declared):
    scripts, modules, targets = declared
    assert {'tspfl_sim', 'tspfl_planner', 'tspfl_controller', 'tspfl_bringup',
            'tspfl_recording'} <= set(scripts)
    assert 'sim_node' in scripts['tspfl_sim'] and 'tspfl_review' in scripts['tspfl_recording']
    assert {'setup', 'test', 'demo'} <= targets
    assert 'tspfl_recording.review' in modules


@pytest.mark.parametrize('page', PAGES, ids=[p.name for p in PAGES])
def test_commands_name_existing_executables(page, declared):
    scripts, modules, _ = declared
    assert executable_problems(page.read_text(), scripts, modules) == []


@pytest.mark.parametrize('page', PAGES, ids=[p.name for p in PAGES])
def test_links_and_images_resolve(page):
    assert link_problems(page, page.read_text()) == []


@pytest.mark.parametrize('page', PAGES, ids=[p.name for p in PAGES])
def test_make_targets_exist(page, declared):
    assert make_problems(page.read_text(), declared[2]) == []


@pytest.mark.parametrize('page', PAGES, ids=[p.name for p in PAGES])
def test_pages_carry_no_development_history(page):
    assert HISTORY.findall(page.read_text()) == []


def test_readme_is_short():
    lines = (REPO / 'README.md').read_text().splitlines()
    assert len(lines) <= 250, f'README.md has {len(lines)} lines; move detail into docs/'


def test_the_product_carries_no_development_history():
    """README, docs, code, tests, bench, config and tools: say what the code
    does, not when or why it changed (git log holds that)."""
    hits = []
    roots = ['README.md', 'docs', 'src', 'test', 'bench', 'config', 'tools']
    for root in roots:
        path = REPO / root
        files = [path] if path.is_file() else [p for p in path.rglob('*') if p.is_file()]
        for f in files:
            if '__pycache__' in f.parts or f.suffix in ('.png', '.gif', '.pyc'):
                continue
            if f == Path(__file__).resolve():
                continue                    # this file spells out the patterns
            try:
                text = f.read_text()
            except UnicodeDecodeError:
                continue
            for n, line in enumerate(text.splitlines(), 1):
                if HISTORY.search(line):
                    hits.append(f'{f.relative_to(REPO)}:{n}: {line.strip()}')
    assert hits == []


# -- the checks can fail --------------------------------------------------------

def test_executable_check_catches_unknown_names(declared):
    scripts, modules, _ = declared
    text = ('```bash\n'
            'tspfl_reveiw bags/x        # misspelt\n'
            'ros2 run tspfl_sim planner_node --ros-args\n'
            'python -m tspfl_bringup.no_such_module\n'
            'python bench/no_such_bench.py\n'
            'sim_node --ros-args \\\n    --params-file config/pa.yaml && plan_client --seed 1\n'
            '```\n'
            '```text\nnot_a_node   # output blocks are not commands\n```\n'
            'Inline: `ros2 run tspfl_planner plan_node` and `tspfl_recrod -o x`; '
            '`tspfl_msgs` is a package, `sim_node --ros-args` fine.\n')
    problems = executable_problems(text, scripts, modules)
    assert len(problems) == 6, problems
    assert any('tspfl_reveiw' in p for p in problems)
    assert any('ros2 run tspfl_sim planner_node' in p for p in problems)


def test_link_check_catches_broken_links_and_anchors(tmp_path):
    (tmp_path / 'other.md').write_text('# Other page\n\n## A section\n')
    page = tmp_path / 'page.md'
    text = ('[ok](other.md) [ok too](other.md#a-section) [web](https://example.org)\n'
            '[gone](missing.md) ![pic](figures/none.png) [bad anchor](other.md#nope)\n'
            '[own](#here)\n\n## Here\n'
            '```\n[inside a code block](not_checked.md)\n```\n')
    problems = link_problems(page, text)
    assert len(problems) == 3, problems
    assert any('missing.md' in p for p in problems)
    assert any('none.png' in p for p in problems)
    assert any('#nope' in p for p in problems)


def test_make_check_catches_unknown_targets(tmp_path):
    makefile = tmp_path / 'Makefile'
    makefile.write_text('.PHONY: all demo\nall: test\n\ndemo: setup\n\t@echo $(ARGS)\n')
    targets = make_targets(makefile)
    assert targets == {'all', 'demo'}
    text = 'Run `make demo` or `make dmeo`.\n```bash\nmake demo ARGS=x && make install\n```\n'
    problems = make_problems(text, targets)
    assert sorted(problems) == ['make dmeo: no such target in the Makefile',
                                'make install: no such target in the Makefile']


def test_history_check_catches_history():
    # (split so that a grep of the repository for these patterns stays quiet)
    assert HISTORY.search('Since sess' + 'ion 5 the search is lazy')
    assert HISTORY.search('as issue ' + '4 asked')
    assert HISTORY.search('the recorder (issue ' + '6)')
    assert not HISTORY.search('every pytest session claims a domain')


def test_slugs_follow_github():
    assert slug('The plan\'s own feedback') == 'the-plans-own-feedback'
    assert slug('`sim`: sim_node (tspfl_sim)') == 'sim-sim_node-tspfl_sim'
    assert slug('robot.*: the robot, shared by sim') == 'robot-the-robot-shared-by-sim'
