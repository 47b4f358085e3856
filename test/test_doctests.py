"""The Examples sections of the library's docstrings run and give what they print."""

import doctest

from grasp_friction_node import decomposition
import pytest


@pytest.mark.parametrize('module', [decomposition])
def test_docstring_examples(module):
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0
    assert result.failed == 0
