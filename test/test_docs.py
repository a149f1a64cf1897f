"""The README and the launch file stay in step with the code."""

import ast
import re
import subprocess
import sys

from executables import declared_executables, REPO

README = (REPO / 'README.md').read_text()


def test_readme_parameter_tables_are_generated_from_the_code():
    result = subprocess.run([sys.executable, str(REPO / 'scripts/readme_tables.py'), '--check'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    for module in ('kinematics_node', 'task_priority_controller', 'arm_simulator',
                   'rp_simulator'):
        block = README.split(f'<!-- parameters:{module} -->')[1].split('<!-- /parameters')[0]
        assert block.count('\n|') > 3, f'{module} table is empty'


def test_readme_lists_every_executable():
    table = README.split('## Executables')[1].split('##')[0]
    listed = set(re.findall(r'^\| `(\w+)` \|', table, re.M))
    assert listed == set(declared_executables())


def test_readme_gives_the_two_commands_and_they_exist():
    for script in ('scripts/demo.sh', 'scripts/test.sh'):
        assert f'./{script}' in README
        assert (REPO / script).is_file()
    assert 'scripts/test.sh' in (REPO / '.ci/run').read_text()


def test_launch_file_is_valid_python_and_uses_existing_configs_and_executables():
    source = (REPO / 'launch/demo.launch.py').read_text()
    ast.parse(source)
    for name in re.findall(r"params\('(\w+)'\)", source):
        assert (REPO / 'config' / f'{name}.yaml').is_file(), name
    for exe in re.findall(r"executable='(\w+)'", source):
        assert exe in declared_executables(), exe
