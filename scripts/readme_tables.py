#!/usr/bin/env python3
"""Regenerate the README's parameter tables from the nodes' ParameterSpec tables.

    python scripts/readme_tables.py          # rewrite README.md in place
    python scripts/readme_tables.py --check  # exit 1 if README.md is out of date

Each table sits between '<!-- parameters:NODE_MODULE -->' and '<!-- /parameters -->', where
NODE_MODULE is a module of robotics2_ros.nodes (its PARAMETERS), or NODE_MODULE.NAME for another
table of that module.
"""

import importlib
from pathlib import Path
import re
import sys

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from robotics2_ros.ros.parameters import markdown_table  # noqa: E402

PATTERN = re.compile(r'(<!-- parameters:([\w.]+) -->\n)(.*?)(<!-- /parameters -->)', re.S)


def render(text: str) -> str:
    """Return README text with every parameter table regenerated."""
    def table(match):
        name, _, attribute = match.group(2).partition('.')
        module = importlib.import_module(f'robotics2_ros.nodes.{name}')
        specs = getattr(module, attribute or 'PARAMETERS')
        # A node's table ends with the parameters every node has; a partial one does not.
        return (match.group(1) + markdown_table(specs, common=not attribute) + '\n'
                + match.group(4))
    return PATTERN.sub(table, text)


def main():
    readme = REPO / 'README.md'
    text = readme.read_text()
    new = render(text)
    if '--check' in sys.argv:
        if new != text:
            print('README.md parameter tables are out of date: run scripts/readme_tables.py')
            return 1
        return 0
    readme.write_text(new)
    return 0


if __name__ == '__main__':
    sys.exit(main())
