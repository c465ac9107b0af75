"""The python blocks of the documents that take long (docs/library.md): full tier."""

import pytest
from test_docs import SLOW_PYTHON, run_python_blocks


@pytest.mark.slow
@pytest.mark.long
@pytest.mark.parametrize("path", sorted(SLOW_PYTHON))
def test_long_python_blocks_run(path):
    run_python_blocks(path)
