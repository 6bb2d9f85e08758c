"""rsrl_common.markdown.table: the shared Markdown table writer."""
from __future__ import annotations

import pytest

from rsrl_common.markdown import table


def test_plain_table_is_github_markdown():
    assert table(["length", "mean"], [[0.5, "198.30"], ["0.6", 7]]) == [
        "| length | mean |", "|---|---|", "| 0.5 | 198.30 |", "| 0.6 | 7 |"]


def test_aligned_table_pads_and_right_aligns_every_column():
    lines = table(["pole", "mean"], [["0.2", "196.70"], ["0.25", "9.00"]], aligned=True)
    assert lines == ["| pole |   mean |", "|-----:|-------:|", "|  0.2 | 196.70 |", "| 0.25 |   9.00 |"]
    assert len({len(line) for line in lines}) == 1


def test_a_row_with_the_wrong_number_of_cells_is_refused():
    with pytest.raises(ValueError, match="row 1 has 1 cells, the header 2"):
        table(["a", "b"], [[1, 2], [3]])


def test_no_rows_gives_header_and_rule():
    assert table(["a"], []) == ["| a |", "|---|"]
    assert table(["ab"], [], aligned=True) == ["| ab |", "|---:|"]
