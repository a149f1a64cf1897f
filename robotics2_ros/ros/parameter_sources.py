"""Where a node's start-up parameters come from: ``--params-file`` sections and ``-p`` rules.

rclpy hands a node its overrides merged into one dict, with no word on where each came from;
to refuse a typo (``parameters.declare_parameters``) the suite must tell a name given to this
node from one given to every node by a wildcard section (``/**:``), which other nodes may
need.  So this module reads the process's ``--ros-args`` as rcl does:

* ``--params-file FILE``: each top-level key path ending in ``ros__parameters`` is a section
  for the node it names (nested keys are namespaces: ``arm3r: {kinematics: ...}`` is
  ``arm3r/kinematics``); its nested parameter keys are joined with dots (``ee: {type: x}`` is
  ``ee.type``);
* ``-p [node:]name:=value``: a rule for that node, or for every node of the process without a
  node name (one node per process here, so it is meant for this one).

A section applies to a node when its key matches the node's fully qualified name the way
rclpy matches it (a leading ``/`` added, ``/*`` standing for one name component, ``/**`` for
any number).  It is a wildcard section, meant for several nodes, when its node name itself is
a wildcard (``/**``, ``/arm3r/*``); ``/**/kinematics`` names one node in any namespace.
No rclpy import: the module is pure, and the node passes its name and argv.
"""

from dataclasses import dataclass
import re
from typing import List, Optional, Sequence, Tuple

import yaml

ROS_ARGS = '--ros-args'
PARAMETER_FLAGS = ('-p', '--param')
PARAMS_FILE_FLAG = '--params-file'


@dataclass(frozen=True)
class Section:
    """The parameters one source gives one node key.

    Attributes:
        source: the params file path, or ``-p`` for command-line rules.
        node_key: the node key as written (``/**``, ``kinematics``, ``/arm3r/kinematics``), or
            None for a ``-p`` rule without a node name (every node of the process).
        names: the parameter names it sets.

    """

    source: str
    node_key: Optional[str]
    names: Tuple[str, ...]

    @property
    def is_wildcard(self) -> bool:
        """True for a key whose node name is a wildcard (``/**``, ``/arm3r/*``): shared.

        ``/**/kinematics`` names one node (in any namespace): not a wildcard here.
        """
        return self.node_key is not None and '*' in base_name(self.node_key)

    def applies_to(self, node_fqn: str) -> bool:
        """Tell whether this section sets parameters of the node named ``node_fqn``."""
        return self.node_key is None or node_key_matches(self.node_key, node_fqn)


def node_key_matches(node_key: str, node_fqn: str) -> bool:
    r"""Tell whether a params-file node key selects ``node_fqn``, as rclpy decides it.

    rclpy (``_populate_node_parameters_from_rcl_params``) prefixes a ``/`` and replaces every
    ``/*`` by the regular expression ``(/\w+)``, so ``/**`` becomes ``(/\w+)*``.
    """
    key = node_key if node_key.startswith('/') else '/' + node_key
    try:
        return re.fullmatch(key.replace('/*', r'(/\w+)'), node_fqn) is not None
    except re.error:
        return False


def ros_arguments(argv: Sequence[str]) -> Tuple[List[str], List[str]]:
    """Return (params files, ``-p`` rules) of the ``--ros-args`` scopes of ``argv``, in order.

    A scope runs from ``--ros-args`` to ``--`` or the end, as rcl reads it.
    """
    files, rules = [], []
    in_scope = False
    args = list(argv)
    i = 0
    while i < len(args):
        arg = args[i]
        if arg == ROS_ARGS:
            in_scope = True
        elif arg == '--':
            in_scope = False
        elif in_scope and arg in PARAMETER_FLAGS + (PARAMS_FILE_FLAG,) and i + 1 < len(args):
            (files if arg == PARAMS_FILE_FLAG else rules).append(args[i + 1])
            i += 1
        i += 1
    return files, rules


def rule_section(rule: str) -> Optional[Section]:
    """Return the section of one ``-p`` rule ``[node:]name:=value`` (None if malformed)."""
    if ':=' not in rule:
        return None
    target = rule.split(':=', 1)[0]
    node_key, _, name = target.rpartition(':')
    return Section('-p', node_key or None, (name,))


def file_sections(path: str) -> List[Section]:
    """Return the sections of a params file, in file order.

    Raises:
        OSError, yaml.YAMLError: the file cannot be read (rcl read it before the node was made,
            so only a file changed since would do that).

    """
    with open(path, encoding='utf-8') as stream:
        # Every scalar a string: keys such as ``on`` or ``1`` stay names, as rcl keeps them.
        doc = yaml.load(stream, Loader=yaml.BaseLoader)
    sections = []
    _walk_nodes(doc, [], path, sections)
    return sections


def _walk_nodes(tree, path: List[str], source: str, out: List[Section]) -> None:
    if not isinstance(tree, dict):
        return
    for key, value in tree.items():
        if key == 'ros__parameters':
            out.append(Section(source, '/'.join(path), tuple(flatten_names(value))))
        else:
            _walk_nodes(value, path + [str(key)], source, out)


def flatten_names(tree, prefix: str = '') -> List[str]:
    """Parameter names of a ``ros__parameters`` mapping: nested keys joined with dots."""
    if not isinstance(tree, dict):
        return []
    names = []
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict) and value:
            names += flatten_names(value, name + '.')
        else:
            names.append(name)
    return names


def command_line_sections(argv: Sequence[str]) -> Tuple[List[Section], List[str]]:
    """Return every section of ``argv`` (files first, then ``-p`` rules) and unreadable files.

    A file that cannot be read again is reported, not raised: the names it gave are then taken
    as given to the node directly (the strict reading).
    """
    files, rules = ros_arguments(argv)
    sections, unreadable = [], []
    for path in files:
        try:
            sections += file_sections(path)
        except (OSError, yaml.YAMLError):
            unreadable.append(path)
    sections += [s for s in (rule_section(r) for r in rules) if s is not None]
    return sections, unreadable


def wildcard_only_names(sections: Sequence[Section], node_fqn: str) -> set:
    """Return the names that reach ``node_fqn`` only through wildcard sections (``/**``)."""
    wildcard, direct = set(), set()
    for section in sections:
        if section.applies_to(node_fqn):
            (wildcard if section.is_wildcard else direct).update(section.names)
    return wildcard - direct


def stray_sections(sections: Sequence[Section], node_fqn: str) -> List[Section]:
    """Return the sections naming a node (not a wildcard) that ``node_fqn`` is not."""
    return [s for s in sections
            if s.node_key is not None and not s.is_wildcard and not s.applies_to(node_fqn)]


def base_name(node_key: str) -> str:
    """Return a node key's last name (``/arm3r/kinematics`` -> ``kinematics``)."""
    return node_key.rstrip('/').rsplit('/', 1)[-1]
