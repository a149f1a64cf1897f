"""The README's layout section follows the tree: every module listed, nothing that is not there."""

import re

from executables import REPO

LAYERS = ('core', 'ros', 'nodes', 'tools')


def _layout_block():
    text = (REPO / 'README.md').read_text()
    match = re.search(r'<!-- layout -->\n```\n(.*?)```\n<!-- /layout -->', text, re.S)
    assert match, 'README.md has no <!-- layout --> block'
    return match.group(1)


def test_the_readme_layout_lists_every_module_of_every_layer_and_only_those():
    # Indentation nests folders (core/ then arms/ under it), so a subpackage is checked too.
    block = _layout_block()
    listed = set()
    folders = []  # (indent, name) of the folders open above the current line
    for line in block.splitlines():
        head = line.split()[0] if line.split() else ''
        indent = len(line) - len(line.lstrip())
        while folders and folders[-1][0] >= indent:
            folders.pop()
        if head.endswith('/'):
            folders.append((indent, head[:-1]))
            continue
        module = re.fullmatch(r'([a-z_0-9]+)\.py', head)
        if module and len(folders) >= 2 and folders[1][1] in LAYERS:
            listed.add('/'.join([f for _, f in folders[1:]] + [head]))
    package = REPO / 'robotics2_ros'
    actual = {str(p.relative_to(package)) for layer in LAYERS
              for p in (package / layer).rglob('*.py') if p.name != '__init__.py'}
    assert listed - actual == set(), 'README lists modules that do not exist'
    assert actual - listed == set(), 'README does not list these modules'


def _defined_tests():
    defined = {}
    for path in (REPO / 'test').glob('test_*.py'):
        defined[path.name] = set(re.findall(r'^def (test_\w+)\(', path.read_text(), re.M))
    return defined


def test_the_robustness_catalogue_cites_only_tests_that_exist_in_the_file_named():
    # `file.py::test` names the file; a bare `::test` is in the last file named on that row.
    defined = _defined_tests()
    missing = []
    for row in (REPO / 'docs/robustness.md').read_text().splitlines():
        if not row.startswith('|'):
            continue
        current = None
        for file, name in re.findall(r'`(test_\w+\.py)?::(test_\w+)', row):
            current = file or current
            if current is None or name not in defined.get(current, ()):
                missing.append(f'{current}::{name}')
    assert missing == []
    assert sum(len(v) for v in defined.values()) > 100
