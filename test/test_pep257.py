from pathlib import Path

from ament_pep257.main import main
import pytest

ROOT = Path(__file__).resolve().parents[1]
# Named explicitly: the default '.' would also check build/, install/ and log/.
LINTED = ('grasp_friction_node', 'test', 'bench', 'scripts', 'setup.py')


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257(monkeypatch):
    monkeypatch.chdir(ROOT)
    paths = [name for name in LINTED if (ROOT / name).exists()]
    rc = main(argv=paths)
    assert rc == 0, 'Found code style errors / warnings'
